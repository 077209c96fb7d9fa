//! Self-collision checking on the URDF collision geometry with `parry3d` (f32).
//!
//! A [`CollisionModel`] is built once per robot: primitives become parry shapes, meshes (STL,
//! Collada, OBJ) become their convex hulls (computed once, shared between links using the same file and scale), and the
//! list of pairs to test is fixed: pairs of geometries on different bodies, minus the SRDF's
//! `disable_collisions` pairs, minus (optionally) pairs on adjacent bodies (parent and child through a
//! moving joint, after fixed-joint merging). It is `Send + Sync`: share it between threads and give
//! each thread its own [`CollisionData`].
//!
//! Pair counts on TALOS (`talos_reduced.urdf` + `talos.srdf`): 1235 pairs of geometries on different
//! bodies, 887 after removing the disabled pairs (as the reference), 883 after also skipping adjacent
//! bodies (the four pairs between each gripper's moving finger body and `arm_*_7_link`'s merged
//! fingers, which the SRDF does not list).
//!
//! Measured collision-free rate of uniform sampling on TALOS (base fixed): 34 % with the default
//! settings (883 pairs), 21 % with the 887 reference pairs (the four extra gripper pairs overlap
//! often as convex hulls). The reference, on the triangle meshes themselves, is about 36 %: convex
//! hulls are conservative (larger), so a few configurations free on the meshes are rejected here.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Mat3, Pose, Rotation, Vector};
use parry3d::shape::{ConvexPolyhedron, SharedShape};
use serde::{Deserialize, Serialize};

mod gjk;
mod hull;

use hull::Hull;

use crate::kinematics::forward_kinematics;
use crate::model::spatial::{self, Placement};
use crate::model::{GeometryShape, MAX_FILE_BYTES, ModelError, RobotData, RobotModel};

/// Which pairs are tested.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CollisionSettings {
    /// Remove the model's disabled pairs (from its SRDF).
    pub use_disabled_pairs: bool,
    /// Skip pairs of geometries on adjacent bodies.
    pub skip_adjacent: bool,
}

impl Default for CollisionSettings {
    fn default() -> Self {
        Self {
            use_disabled_pairs: true,
            skip_adjacent: true,
        }
    }
}

/// Sizes of the pair list at each filtering step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairCounts {
    /// Pairs of geometries on different bodies.
    pub different_bodies: usize,
    /// After removing disabled pairs (if enabled).
    pub after_disabled: usize,
    /// After skipping adjacent bodies (if enabled): the pairs tested.
    pub tested: usize,
}

/// A distance between two objects (m) and their indices (into [`CollisionModel::objects`]).
pub type PairDistance = (f64, (usize, usize));

/// One collision object.
#[derive(Clone, Debug)]
pub struct CollisionObject {
    /// URDF link.
    pub link: String,
    /// Body carrying it.
    pub body: usize,
    /// Placement of the parry shape in the body frame (includes the z-to-y turn of cylinders).
    pub placement: Placement,
    /// The shape.
    pub shape: SharedShape,
    local_aabb: Aabb,
    /// Centre of the shape's local box (object frame) and the radius of the ball about it that
    /// holds the box: a point of the shape moves at most `|dc| + radius |R' - R|` when the frame
    /// moves and the centre moves by `dc` (about the centre rather than the frame origin, which
    /// often sits at the joint at one end of the link: half the rotation term for a long link).
    center: [f64; 3],
    radius: f64,
    /// The vertices and edge graph of a mesh's hull (`None` for primitives).
    hull: Option<Arc<Hull>>,
}

/// The collision model of a robot (built once).
#[derive(Clone, Debug)]
pub struct CollisionModel {
    /// Objects, one per `<collision>` element.
    pub objects: Vec<CollisionObject>,
    /// Pairs of object indices tested.
    pub pairs: Vec<(usize, usize)>,
    /// Pair counts.
    pub counts: PairCounts,
}

/// A colliding pair.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CollisionPair {
    /// First link.
    pub link_a: String,
    /// Second link.
    pub link_b: String,
    /// Object indices.
    pub objects: (usize, usize),
}

/// Two geometries of a tested pair near each other: their signed distance (negative when they
/// overlap: the penetration depth), the closest points on each (world) and the unit normal from the
/// first towards the second.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proximity {
    /// Object indices (into [`CollisionModel::objects`]).
    pub objects: (usize, usize),
    /// Signed distance (m).
    pub distance: f64,
    /// Closest point on the first object.
    pub point_a: [f64; 3],
    /// Closest point on the second object.
    pub point_b: [f64; 3],
    /// Unit normal from the first object towards the second.
    pub normal: [f64; 3],
}

/// Per-thread working values for collision checks.
#[derive(Clone, Debug)]
pub struct CollisionData {
    /// Kinematics workspace.
    pub robot: RobotData,
    poses: Vec<Pose>,
    aabbs: Vec<Aabb>,
    /// World placements of the objects in `f64` (for the hulls' own distance).
    frames: Vec<Placement>,
    /// Per object, an upper bound of the path length of its points since `data` was made: the sum
    /// of the [`displacement`]s between its successive placements.
    travel: Vec<f64>,
    /// Per tested pair, the last distance known and how far its objects had travelled then.
    bounds: Vec<PairBound>,
    /// Per tested pair of hulls, where the last GJK ended (the next one starts there).
    warm: Vec<WarmStart>,
    /// The tested pair (index into [`CollisionModel::pairs`]) closest at the last
    /// [`CollisionModel::min_distance`].
    closest: Option<usize>,
}

/// A lower bound of a pair's distance at earlier placements of its two objects. The distance
/// between two shapes shrinks at most by how far their points move, and a point moves no farther
/// than the path it travels, so after the objects travelled `da` and `db` (sums of
/// [`displacement`]s over the placements since) the pair is still at least `distance - da - db`
/// apart: pairs whose bound stays above the distance of interest need no new GJK (the checks of
/// consecutive samples of a motion reuse each other's distances). Per-object path lengths make the
/// test two subtractions per pair (a motion step checks hundreds of pairs and measures a few).
#[derive(Clone, Copy, Debug)]
struct PairBound {
    /// Lower bound of the distance when it was recorded (`-inf`: nothing known).
    distance: f64,
    /// The objects' travel ([`CollisionData::travel`]) when it was recorded.
    travel: [f64; 2],
}

/// Where a pair's last GJK ended: its separating direction (the first object's closest point less
/// the second's; zero when unknown or touching) and the hull vertices of its last support points.
/// Successive samples of a motion move the pair little, so GJK restarted there converges in a
/// couple of iterations and the support hill climbs in a step or two.
#[derive(Clone, Copy, Debug, Default)]
struct WarmStart {
    direction: [f64; 3],
    vertices: [usize; 2],
}

/// Absolute allowance of a [`PairBound`] for rounding (m): the GJK distance is within `1e-12`
/// relative of the hulls' and the motion bound's square root loses at most `1e-8` m on a 1 m shape.
const BOUND_ROUNDING: f64 = 1e-7;
/// Allowance per placement for the rounding of a [`displacement`]'s rotation term, per metre of
/// radius: `sqrt(3 - tr)` loses up to `sqrt(1e-15)` when the trace is rounded (it is added to every
/// step of an object's travel, where the one-off [`BOUND_ROUNDING`] would not cover thousands).
const ROTATION_ROUNDING: f64 = 4e-8;
/// Further allowance for parry's `f32` distances of primitives (m).
const BOUND_F32: f64 = 1e-5;

/// The farthest any point within `radius` of `center` (frame coordinates) moves when the frame goes
/// from `from` to `to`: `|c' - c| + radius |R' - R|` for the centre's world positions `c`, `c'`,
/// with the spectral norm `|R' - R| = 2 sin(θ/2) = sqrt(3 - tr(R' Rᵀ))` for the angle `θ` of the
/// relative rotation.
fn displacement(from: &Placement, to: &Placement, center: &[f64; 3], radius: f64) -> f64 {
    let dp = spatial::sub(&to.act(center), &from.act(center));
    let mut tr = 0.0;
    for (a, b) in to.rotation.iter().zip(&from.rotation) {
        tr += a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    }
    spatial::dot(&dp, &dp).sqrt() + radius * (3.0 - tr).max(0.0).sqrt()
}

impl CollisionData {
    /// Workspace for `model` and `cmodel`.
    pub fn new(model: &RobotModel, cmodel: &CollisionModel) -> Self {
        let n = cmodel.objects.len();
        Self {
            robot: RobotData::new(model),
            poses: vec![Pose::IDENTITY; n],
            aabbs: vec![Aabb::new_invalid(); n],
            frames: vec![Placement::identity(); n],
            travel: vec![0.0; n],
            bounds: vec![
                PairBound {
                    distance: f64::NEG_INFINITY,
                    travel: [0.0; 2],
                };
                cmodel.pairs.len()
            ],
            warm: vec![WarmStart::default(); cmodel.pairs.len()],
            closest: None,
        }
    }
}

fn to_pose(p: &Placement) -> Pose {
    let r = &p.rotation;
    let col = |k: usize| Vector::new(r[0][k] as f32, r[1][k] as f32, r[2][k] as f32);
    let rot = Rotation::from_mat3(&Mat3::from_cols(col(0), col(1), col(2))).normalize();
    let t = Vector::new(
        p.translation[0] as f32,
        p.translation[1] as f32,
        p.translation[2] as f32,
    );
    Pose::from_parts(t, rot)
}

/// The vertices of a mesh file: STL (`stl_io`), Collada `.dae` and Wavefront `.obj` (`mesh-loader`).
///
/// Collada files are read as assimp (Pinocchio's loader) reads them: the `<unit meter>` scale and the
/// node transforms apply, and a `Y_UP` or `X_UP` `<up_axis>` is turned to z up.
fn mesh_vertices(path: &Path) -> Result<Vec<[f32; 3]>, String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let len = std::fs::metadata(path).map_err(|e| e.to_string())?.len();
    if len > MAX_FILE_BYTES {
        return Err(format!(
            "{len} bytes, more than the {MAX_FILE_BYTES} a mesh file may have"
        ));
    }
    match ext.as_str() {
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
            let mesh = stl_io::read_stl(&mut f).map_err(|e| e.to_string())?;
            Ok(mesh.vertices.iter().map(|v| v.0).collect())
        }
        "dae" | "obj" => {
            let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
            let loader = mesh_loader::Loader::default();
            let scene = if ext == "dae" {
                loader.load_collada_from_slice(&bytes, path)
            } else {
                loader.load_obj_from_slice(&bytes, path)
            }
            .map_err(|e| e.to_string())?;
            let turn = if ext == "dae" {
                collada_up_axis(&bytes)?
            } else {
                UpAxis::Z
            };
            Ok(scene
                .meshes
                .iter()
                .flat_map(|m| m.vertices.iter())
                .map(|&[x, y, z]| match turn {
                    // assimp's Collada importer: Y_UP (x, y, z) -> (x, -z, y); X_UP -> (-y, x, z).
                    UpAxis::Z => [x, y, z],
                    UpAxis::Y => [x, -z, y],
                    UpAxis::X => [-y, x, z],
                })
                .collect())
        }
        _ => Err(format!(
            "unsupported mesh format `.{ext}` (STL, Collada .dae and .obj are read)"
        )),
    }
}

/// The up axis a Collada file declares.
#[derive(Clone, Copy)]
enum UpAxis {
    X,
    Y,
    Z,
}

/// `<asset><up_axis>` of a Collada document (`Y_UP` when absent, as the specification says).
fn collada_up_axis(bytes: &[u8]) -> Result<UpAxis, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8 text: {e}"))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    let axis = doc
        .root_element()
        .children()
        .find(|n| n.has_tag_name("asset") || n.tag_name().name() == "asset")
        .and_then(|a| a.children().find(|n| n.tag_name().name() == "up_axis"))
        .and_then(|n| n.text())
        .map(str::trim);
    Ok(match axis {
        Some("Z_UP") => UpAxis::Z,
        Some("X_UP") => UpAxis::X,
        _ => UpAxis::Y,
    })
}

fn load_hull(path: &Path, scale: [f64; 3]) -> Result<(SharedShape, Arc<Hull>), ModelError> {
    let bad = |problem: String| ModelError::BadMesh {
        file: path.to_path_buf(),
        problem,
    };
    let vertices = mesh_vertices(path).map_err(bad)?;
    let pts: Vec<Vector> = vertices
        .iter()
        .map(|v| {
            Vector::new(
                v[0] * scale[0] as f32,
                v[1] * scale[1] as f32,
                v[2] * scale[2] as f32,
            )
        })
        .collect();
    if pts.len() < 4 {
        return Err(bad(format!("{} vertices: no volume", pts.len())));
    }
    if pts.iter().any(|p| !p.is_finite()) {
        return Err(bad("a vertex is not finite".into()));
    }
    let hull =
        ConvexPolyhedron::from_convex_hull(&pts).ok_or_else(|| bad("convex hull failed".into()))?;
    let graph = Arc::new(Hull::new(&hull));
    Ok((SharedShape::new(hull), graph))
}

impl CollisionModel {
    /// Builds the collision model of `model`.
    ///
    /// # Errors
    /// [`ModelError::BadMesh`] when a mesh cannot be read or has no convex hull;
    /// [`ModelError::InvalidValue`] for a non-positive primitive size.
    pub fn new(model: &RobotModel, settings: &CollisionSettings) -> Result<Self, ModelError> {
        let mut hulls: BTreeMap<(PathBuf, [u64; 3]), (SharedShape, Arc<Hull>)> = BTreeMap::new();
        let mut objects = Vec::with_capacity(model.geometries.len());
        let positive = |what: &'static str, x: f64| {
            if x > 0.0 && x.is_finite() {
                Ok(x as f32)
            } else {
                Err(ModelError::InvalidValue { what, value: x })
            }
        };
        // parry's cylinders and capsules run along y; URDF's along z: turn by +90 deg about x.
        let z_to_y = Placement {
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            translation: [0.0; 3],
        };
        for g in &model.geometries {
            let mut hull = None;
            let (shape, placement) = match &g.shape {
                GeometryShape::Box { size } => (
                    SharedShape::cuboid(
                        positive("box size", size[0])? / 2.0,
                        positive("box size", size[1])? / 2.0,
                        positive("box size", size[2])? / 2.0,
                    ),
                    g.placement,
                ),
                GeometryShape::Sphere { radius } => (
                    SharedShape::ball(positive("sphere radius", *radius)?),
                    g.placement,
                ),
                GeometryShape::Cylinder { radius, length } => (
                    SharedShape::cylinder(
                        positive("cylinder length", *length)? / 2.0,
                        positive("cylinder radius", *radius)?,
                    ),
                    g.placement.compose(&z_to_y),
                ),
                GeometryShape::Capsule { radius, length } => (
                    SharedShape::capsule_z(
                        positive("capsule length", *length)? / 2.0,
                        positive("capsule radius", *radius)?,
                    ),
                    g.placement,
                ),
                GeometryShape::Mesh { path, scale, .. } => {
                    let key = (path.clone(), scale.map(f64::to_bits));
                    let (s, h) = match hulls.get(&key) {
                        Some(sh) => sh.clone(),
                        None => {
                            let (s, h) = load_hull(path, *scale)?;
                            hulls.insert(key, (s.clone(), h.clone()));
                            (s, h)
                        }
                    };
                    hull = Some(h);
                    (s, g.placement)
                }
            };
            let local_aabb = shape.compute_local_aabb();
            let (lo, hi) = (local_aabb.mins, local_aabb.maxs);
            let center = [
                0.5 * (f64::from(lo.x) + f64::from(hi.x)),
                0.5 * (f64::from(lo.y) + f64::from(hi.y)),
                0.5 * (f64::from(lo.z) + f64::from(hi.z)),
            ];
            let radius = local_aabb
                .vertices()
                .iter()
                .map(|v| {
                    let d = [
                        f64::from(v.x) - center[0],
                        f64::from(v.y) - center[1],
                        f64::from(v.z) - center[2],
                    ];
                    spatial::dot(&d, &d).sqrt()
                })
                .fold(0.0, f64::max);
            objects.push(CollisionObject {
                link: g.link.clone(),
                body: g.body,
                placement,
                shape,
                local_aabb,
                center,
                radius,
                hull,
            });
        }
        let disabled: BTreeSet<(&str, &str)> = model
            .disabled_collisions
            .iter()
            .flat_map(|(a, b)| [(a.as_str(), b.as_str()), (b.as_str(), a.as_str())])
            .collect();
        let mut counts = PairCounts {
            different_bodies: 0,
            after_disabled: 0,
            tested: 0,
        };
        let mut pairs = Vec::new();
        for i in 0..objects.len() {
            for j in i + 1..objects.len() {
                let (a, b) = (&objects[i], &objects[j]);
                if a.body == b.body {
                    continue;
                }
                counts.different_bodies += 1;
                if settings.use_disabled_pairs
                    && disabled.contains(&(a.link.as_str(), b.link.as_str()))
                {
                    continue;
                }
                counts.after_disabled += 1;
                if settings.skip_adjacent && model.adjacent_bodies(a.body, b.body) {
                    continue;
                }
                pairs.push((i, j));
            }
        }
        counts.tested = pairs.len();
        Ok(Self {
            objects,
            pairs,
            counts,
        })
    }

    fn update(
        &self,
        model: &RobotModel,
        data: &mut CollisionData,
        q: &[f64],
    ) -> Result<(), ModelError> {
        forward_kinematics(model, &mut data.robot, q)?;
        let CollisionData {
            robot,
            poses,
            aabbs,
            frames,
            travel,
            ..
        } = data;
        self.place_objects(&robot.body_placements, poses, aabbs, frames, travel);
        Ok(())
    }

    /// Places the objects from body placements in the world (those of a [`RobotData`] after
    /// forward kinematics), without running the kinematics again.
    pub fn place(&self, body_placements: &[Placement], data: &mut CollisionData) {
        self.place_objects(
            body_placements,
            &mut data.poses,
            &mut data.aabbs,
            &mut data.frames,
            &mut data.travel,
        );
    }

    /// Places every object from the body placements and adds its displacement to its travel.
    fn place_objects(
        &self,
        body_placements: &[Placement],
        poses: &mut [Pose],
        aabbs: &mut [Aabb],
        frames: &mut [Placement],
        travel: &mut [f64],
    ) {
        for (k, o) in self.objects.iter().enumerate() {
            let pl = body_placements[o.body].compose(&o.placement);
            let pose = to_pose(&pl);
            aabbs[k] = o.local_aabb.transform_by(&pose);
            poses[k] = pose;
            travel[k] +=
                displacement(&frames[k], &pl, &o.center, o.radius) + ROTATION_ROUNDING * o.radius;
            frames[k] = pl;
        }
    }

    /// Distance and closest points of the placed convex hulls (mesh objects) of pair `p`, by GJK
    /// in `f64` ([`gjk`]) with support points by hill climbing on the hulls' edges ([`hull`]),
    /// started where the pair's last GJK ended ([`WarmStart`]); `None` for other shapes (parry's
    /// queries serve those).
    fn hull_distance(
        &self,
        data: &mut CollisionData,
        p: usize,
    ) -> Option<(f64, [f64; 3], [f64; 3])> {
        let (i, j) = self.pairs[p];
        let (hi, hj) = (
            self.objects[i].hull.as_deref()?,
            self.objects[j].hull.as_deref()?,
        );
        /// A placed hull's support function, climbing from its last answer (GJK's successive
        /// directions are close).
        struct Support<'a> {
            frame: Placement,
            rt: [[f64; 3]; 3],
            hull: &'a Hull,
            last: std::cell::Cell<usize>,
        }
        impl Support<'_> {
            fn at(&self, d: &[f64; 3]) -> [f64; 3] {
                // Along d in the object's frame, then back to the world.
                let k = self
                    .hull
                    .support(&spatial::mv(&self.rt, d), self.last.get());
                self.last.set(k);
                self.frame.act(&self.hull.points()[k])
            }
        }
        let warm = data.warm[p];
        let (fi, fj) = (data.frames[i], data.frames[j]);
        let (sa, sb) = (
            Support {
                frame: fi,
                rt: spatial::transpose(&fi.rotation),
                hull: hi,
                last: std::cell::Cell::new(warm.vertices[0]),
            },
            Support {
                frame: fj,
                rt: spatial::transpose(&fj.rotation),
                hull: hj,
                last: std::cell::Cell::new(warm.vertices[1]),
            },
        );
        let start = if warm.direction == [0.0; 3] {
            let (ci, cj) = (fi.translation, fj.translation);
            [cj[0] - ci[0], cj[1] - ci[1], cj[2] - ci[2]]
        } else {
            warm.direction
        };
        let (d, pa, pb) = gjk::distance(|x| sa.at(x), |x| sb.at(x), start);
        data.warm[p] = WarmStart {
            direction: if d > 0.0 {
                spatial::sub(&pa, &pb)
            } else {
                warm.direction
            },
            vertices: [sa.last.get(), sb.last.get()],
        };
        Some((d, pa, pb))
    }

    /// The lower bound of pair `p`'s distance now from its last known distance (`-inf` without one).
    fn bound_now(&self, data: &CollisionData, p: usize) -> f64 {
        let b = &data.bounds[p];
        let (i, j) = self.pairs[p];
        // -inf (nothing known) stays -inf.
        b.distance - (data.travel[i] - b.travel[0]) - (data.travel[j] - b.travel[1])
    }

    /// Records `distance`, a lower bound of pair `p`'s distance at the current placements.
    fn record(&self, data: &mut CollisionData, p: usize, distance: f64) {
        let (i, j) = self.pairs[p];
        data.bounds[p] = PairBound {
            distance,
            travel: [data.travel[i], data.travel[j]],
        };
    }

    /// The distance of pair `p` now: GJK between hulls, parry's distance between other shapes (0
    /// for a shape pair parry does not support: counted as touching), recorded for later bounds.
    fn pair_distance(&self, data: &mut CollisionData, p: usize) -> f64 {
        let (i, j) = self.pairs[p];
        let (d, allowance) = match self.hull_distance(data, p) {
            Some((d, _, _)) => (d, BOUND_ROUNDING),
            None => (
                parry3d::query::distance(
                    &data.poses[i],
                    self.objects[i].shape.as_ref(),
                    &data.poses[j],
                    self.objects[j].shape.as_ref(),
                )
                .map_or(0.0, |r| f64::from(r.distance)),
                BOUND_F32,
            ),
        };
        self.record(data, p, d - allowance);
        d
    }

    /// The box distance of pair `p` (a lower bound of the shapes').
    fn box_gap(data: &CollisionData, i: usize, j: usize) -> f64 {
        let (a, b) = (&data.aabbs[i], &data.aabbs[j]);
        let gap = (a.mins - b.maxs).max(b.mins - a.maxs).max(Vector::ZERO);
        f64::from(gap.length())
    }

    /// The tested pairs closer than `margin` after [`Self::place`] (GJK in `f64` between hulls,
    /// parry's contact query with that prediction distance between other shapes and for the normal
    /// of hulls that touch or overlap: those come with a distance <= 0), the closest
    /// `out.capacity()` of them, closest first. Pairs whose
    /// bounding boxes are `margin` apart or more are skipped, and so are pairs whose distance at an
    /// earlier call, less how far their objects moved since, stays at `margin` or more (the result
    /// is that of checking every pair). Allocates nothing when `out` has the capacity for every
    /// candidate pair ([`Self::pairs`]`.len()` at most).
    pub fn proximities(&self, data: &mut CollisionData, margin: f64, out: &mut Vec<Proximity>) {
        let keep = out.capacity();
        out.clear();
        let m = margin as f32;
        for (pi, &(i, j)) in self.pairs.iter().enumerate() {
            let bound = self.bound_now(data, pi);
            if bound >= margin {
                continue;
            }
            let gap = Self::box_gap(data, i, j);
            if gap >= margin {
                if gap > bound {
                    self.record(data, pi, gap - BOUND_F32);
                }
                continue;
            }
            let hull = self.hull_distance(data, pi);
            if let Some((d, _, _)) = hull {
                self.record(data, pi, d - BOUND_ROUNDING);
                if d >= margin {
                    continue;
                }
            }
            let p = match hull {
                Some((d, pa, pb)) if d > 1e-9 => Proximity {
                    objects: (i, j),
                    distance: d,
                    point_a: pa,
                    point_b: pb,
                    normal: [
                        (pb[0] - pa[0]) / d,
                        (pb[1] - pa[1]) / d,
                        (pb[2] - pa[2]) / d,
                    ],
                },
                // Primitives, and hulls that touch or overlap (GJK has no normal there): parry's
                // contact, whose penetration normal lets a damper push overlapping hulls apart.
                _ => {
                    let Ok(Some(c)) = parry3d::query::contact(
                        &data.poses[i],
                        self.objects[i].shape.as_ref(),
                        &data.poses[j],
                        self.objects[j].shape.as_ref(),
                        m,
                    ) else {
                        if hull.is_none() {
                            // Farther than the prediction distance: by how much (recorded), so that
                            // the next calls skip the pair until its objects travel that far.
                            self.pair_distance(data, pi);
                        }
                        continue;
                    };
                    let mut distance = f64::from(c.dist);
                    match hull {
                        // The f64 GJK decides that they touch; parry gives the direction.
                        Some(_) => distance = distance.min(0.0),
                        None => self.record(data, pi, distance - BOUND_F32),
                    }
                    Proximity {
                        objects: (i, j),
                        distance,
                        point_a: [c.point1.x, c.point1.y, c.point1.z].map(f64::from),
                        point_b: [c.point2.x, c.point2.y, c.point2.z].map(f64::from),
                        normal: [c.normal1.x, c.normal1.y, c.normal1.z].map(f64::from),
                    }
                }
            };
            if out.len() < keep {
                out.push(p);
            } else if let Some(worst) = out
                .iter_mut()
                .max_by(|x, y| x.distance.total_cmp(&y.distance))
                .filter(|w| w.distance > p.distance)
            {
                *worst = p;
            }
        }
        out.sort_unstable_by(|x, y| x.distance.total_cmp(&y.distance));
    }

    fn pair_collides(&self, data: &CollisionData, i: usize, j: usize) -> bool {
        if !data.aabbs[i].intersects(&data.aabbs[j]) {
            return false;
        }
        let (a, b) = (&self.objects[i], &self.objects[j]);
        // An unsupported shape pair cannot occur with the shapes built above; count it as a
        // collision rather than silently accepting the configuration.
        parry3d::query::intersection_test(
            &data.poses[i],
            a.shape.as_ref(),
            &data.poses[j],
            b.shape.as_ref(),
        )
        .map(|r| r.intersecting)
        .unwrap_or(true)
    }

    fn pair(&self, i: usize, j: usize) -> CollisionPair {
        CollisionPair {
            link_a: self.objects[i].link.clone(),
            link_b: self.objects[j].link.clone(),
            objects: (i, j),
        }
    }

    /// The first colliding pair at `q`, or `None` when collision-free.
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] on a wrong `q` length.
    pub fn first_collision(
        &self,
        model: &RobotModel,
        data: &mut CollisionData,
        q: &[f64],
    ) -> Result<Option<CollisionPair>, ModelError> {
        self.update(model, data, q)?;
        Ok(self
            .pairs
            .iter()
            .find(|&&(i, j)| self.pair_collides(data, i, j))
            .map(|&(i, j)| self.pair(i, j)))
    }

    /// Whether `q` is in self-collision.
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] on a wrong `q` length.
    pub fn in_collision(
        &self,
        model: &RobotModel,
        data: &mut CollisionData,
        q: &[f64],
    ) -> Result<bool, ModelError> {
        self.update(model, data, q)?;
        Ok(self
            .pairs
            .iter()
            .any(|&(i, j)| self.pair_collides(data, i, j)))
    }

    /// The smallest distance between two geometries of a tested pair at `q` (0 when they touch or
    /// overlap: GJK in `f64` between two convex hulls of meshes, parry's distance between other
    /// shapes) and the pair's object indices, or `None` without pairs. The pair closest at the last
    /// call with this `data` is measured first; then pairs whose lower bound is at least the smallest
    /// distance found so far are skipped: the bounding boxes' distance, and the pair's distance at
    /// an earlier call less how far its objects moved since (so successive configurations of a
    /// motion cost little more than their closest pairs). The result is the minimum over every pair.
    /// Does not allocate.
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] on a wrong `q` length.
    pub fn min_distance(
        &self,
        model: &RobotModel,
        data: &mut CollisionData,
        q: &[f64],
    ) -> Result<Option<PairDistance>, ModelError> {
        self.update(model, data, q)?;
        let first = data.closest.filter(|&p| p < self.pairs.len());
        let mut best: Option<(f64, usize)> = first.map(|p| (self.pair_distance(data, p), p));
        for p in 0..self.pairs.len() {
            if Some(p) == first {
                continue;
            }
            if let Some((d, _)) = best {
                if self.bound_now(data, p) >= d {
                    continue;
                }
                let (i, j) = self.pairs[p];
                if Self::box_gap(data, i, j) >= d {
                    continue;
                }
            }
            let d = self.pair_distance(data, p);
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, p));
            }
        }
        data.closest = best.map(|(_, p)| p);
        Ok(best.map(|(d, p)| (d, self.pairs[p])))
    }

    /// Every colliding pair at `q` (allocates; for diagnostics).
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] on a wrong `q` length.
    pub fn all_collisions(
        &self,
        model: &RobotModel,
        data: &mut CollisionData,
        q: &[f64],
    ) -> Result<Vec<CollisionPair>, ModelError> {
        self.update(model, data, q)?;
        Ok(self
            .pairs
            .iter()
            .filter(|&&(i, j)| self.pair_collides(data, i, j))
            .map(|&(i, j)| self.pair(i, j))
            .collect())
    }
}

/// Collision-free test over every pair of geometries on different bodies regardless of settings,
/// used by tests to see what the filters removed.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn unfiltered_collisions(
    model: &RobotModel,
    cmodel: &CollisionModel,
    data: &mut CollisionData,
    q: &[f64],
) -> Result<Vec<CollisionPair>, ModelError> {
    cmodel.update(model, data, q)?;
    let n = cmodel.objects.len();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if cmodel.objects[i].body != cmodel.objects[j].body && cmodel.pair_collides(data, i, j)
            {
                out.push(cmodel.pair(i, j));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The built-in TALOS (primitives) and, when `../shared` has it, the TALOS URDF (mesh hulls).
    fn talos_models() -> Vec<RobotModel> {
        let mut out = vec![RobotModel::builtin(crate::model::HumanoidPreset::Talos).unwrap()];
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots");
        let dir = root.join("example-robot-data/robots/talos_data");
        if dir.exists() {
            let mut m = RobotModel::from_urdf_file(
                dir.join("robots/talos_reduced.urdf"),
                &crate::model::PackageResolver::new([root.clone()]),
                crate::model::RootJoint::FreeFlyer,
            )
            .unwrap();
            m.apply_srdf(&crate::model::Srdf::from_file(dir.join("srdf/talos.srdf")).unwrap())
                .unwrap();
            out.push(m);
        } else {
            eprintln!("TALOS URDF skipped: ../shared/robots is absent");
        }
        out
    }

    #[test]
    fn reused_distance_bounds_give_the_full_pass_results() {
        // Along a motion sampled at 200 Hz that swings every joint over much of its range (pairs
        // come close, touch and part), the queries with one reused `CollisionData` (which skip pairs
        // by their earlier distances less the objects' travel, and start GJK where the pair's last
        // one ended) return what a fresh one (every pair by its bounding boxes and a cold GJK) does:
        // the same minimum distance and pair, the same proximities. To 1e-9 m on distances and 1e-5
        // on normals, not bit for bit: GJK stops within 1e-12 |v|² of the hulls' distance from either
        // start, so the distances agree to ~1e-12 m and the separating directions to ~1.5e-6 rad
        // (|v - v*|² <= |v|² - |v*|²); the closest points themselves are not unique (parallel faces)
        // and are not compared.
        for m in talos_models() {
            let cm = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
            let mut reused = CollisionData::new(&m, &cm);
            let q0 = m.reference_configuration("half_sitting").unwrap().to_vec();
            let (mut near, mut near_full) = (
                Vec::with_capacity(cm.pairs.len()),
                Vec::with_capacity(cm.pairs.len()),
            );
            let (mut touching, mut close) = (0, 0);
            for k in 0..600 {
                let t = k as f64 / 200.0;
                let mut q = q0.clone();
                for (c, ((x, &lo), &hi)) in q
                    .iter_mut()
                    .zip(&m.lower_limits)
                    .zip(&m.upper_limits)
                    .enumerate()
                    .skip(7)
                {
                    let phase = 0.37 * c as f64;
                    *x += 0.4 * (hi - lo).min(3.0) * (1.3 * t + phase).sin();
                    *x = x.clamp(lo, hi);
                }
                let mut fresh = CollisionData::new(&m, &cm);
                let a = cm.min_distance(&m, &mut reused, &q).unwrap().unwrap();
                let b = cm.min_distance(&m, &mut fresh, &q).unwrap().unwrap();
                assert!(
                    (a.0 - b.0).abs() <= 1e-9,
                    "{} t = {t}: min distance",
                    m.name
                );
                if a.0 <= 0.0 {
                    touching += 1;
                }
                let margin = 0.03;
                let mut fresh = CollisionData::new(&m, &cm);
                cm.update(&m, &mut fresh, &q).unwrap();
                cm.proximities(&mut reused, margin, &mut near);
                cm.proximities(&mut fresh, margin, &mut near_full);
                assert_eq!(
                    near.len(),
                    near_full.len(),
                    "{} t = {t}: proximities",
                    m.name
                );
                for p in &near {
                    let f = near_full
                        .iter()
                        .find(|f| f.objects == p.objects)
                        .unwrap_or_else(|| panic!("{} t = {t}: {:?} only reused", m.name, p));
                    assert!((p.distance - f.distance).abs() <= 1e-9, "{p:?} vs {f:?}");
                    for k in 0..3 {
                        assert!((p.normal[k] - f.normal[k]).abs() <= 1e-5, "{p:?} vs {f:?}");
                    }
                }
                close += near.len();
            }
            eprintln!(
                "{}: {touching} of 600 samples touching, {close} proximities",
                m.name
            );
            assert!(close > 100, "{}: the motion brings pairs close", m.name);
        }
    }

    #[test]
    fn hull_distances_match_the_convex_qp_on_talos() {
        // TALOS's mesh hulls (from ../shared) at random configurations within the limits (seeded):
        // every tested pair of hulls closer than 3 cm by GJK is that far by the convex QP of the
        // hull vertices (1e-6 m), the independent reference (parry's f32 GJK missed by millimetres on
        // such pairs).
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots");
        let dir = root.join("example-robot-data/robots/talos_data");
        if !dir.exists() {
            eprintln!("skipped: ../shared/robots (TALOS files) is absent");
            return;
        }
        let mut m = RobotModel::from_urdf_file(
            dir.join("robots/talos_reduced.urdf"),
            &crate::model::PackageResolver::new([root.clone()]),
            crate::model::RootJoint::FreeFlyer,
        )
        .unwrap();
        m.apply_srdf(&crate::model::Srdf::from_file(dir.join("srdf/talos.srdf")).unwrap())
            .unwrap();
        let cm = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
        let mut cd = CollisionData::new(&m, &cm);
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for _ in 0..6 {
            let mut q = m.reference_configuration("half_sitting").unwrap().to_vec();
            for ((x, &lo), &hi) in q
                .iter_mut()
                .zip(&m.lower_limits)
                .zip(&m.upper_limits)
                .skip(7)
            {
                *x += 0.3 * (rnd() - 0.5) * (hi - lo).min(2.0);
                *x = x.clamp(lo, hi);
            }
            cm.update(&m, &mut cd, &q).unwrap();
            for (p, &(i, j)) in cm.pairs.iter().enumerate() {
                let Some((d, _, _)) = cm.hull_distance(&mut cd, p) else {
                    continue;
                };
                if d <= 0.0 || d > 0.03 {
                    continue;
                }
                let pts = |k: usize| -> Vec<[f64; 3]> {
                    cm.objects[k]
                        .shape
                        .as_convex_polyhedron()
                        .unwrap()
                        .points()
                        .iter()
                        .map(|p| {
                            cd.frames[k].act(&[f64::from(p.x), f64::from(p.y), f64::from(p.z)])
                        })
                        .collect()
                };
                let r = gjk::tests::qp_distance(&pts(i), &pts(j));
                assert!(
                    (d - r).abs() < 1e-6,
                    "{} - {}: gjk {d} vs qp {r}",
                    cm.objects[i].link,
                    cm.objects[j].link
                );
                checked += 1;
            }
        }
        assert!(checked > 5, "only {checked} close pairs");
    }

    #[test]
    fn hill_climbing_supports_match_the_scan_on_talos_hulls() {
        // Every TALOS mesh hull (from ../shared), 200 seeded random directions each, from a random
        // start vertex: the climbed vertex is as far along the direction as the farthest vertex
        // (1e-12 m: the same vertex or a tie).
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/robots");
        let dir = root.join("example-robot-data/robots/talos_data");
        if !dir.exists() {
            eprintln!("skipped: ../shared/robots (TALOS files) is absent");
            return;
        }
        let m = RobotModel::from_urdf_file(
            dir.join("robots/talos_reduced.urdf"),
            &crate::model::PackageResolver::new([root.clone()]),
            crate::model::RootJoint::FreeFlyer,
        )
        .unwrap();
        let cm = CollisionModel::new(&m, &CollisionSettings::default()).unwrap();
        let mut s = 11u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut hulls = 0;
        for o in &cm.objects {
            let Some(h) = o.hull.as_deref() else {
                continue;
            };
            hulls += 1;
            let n = h.points().len();
            for _ in 0..200 {
                let d = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
                let start = ((rnd() * n as f64) as usize).min(n - 1);
                let score = |k: usize| {
                    let p = h.points()[k];
                    p[0] * d[0] + p[1] * d[1] + p[2] * d[2]
                };
                let (a, b) = (h.support(&d, start), h.support_scan(&d));
                assert!(
                    score(b) - score(a) < 1e-12,
                    "{}: climbed {} vs scanned {}",
                    o.link,
                    score(a),
                    score(b)
                );
            }
        }
        assert!(hulls > 20, "only {hulls} mesh hulls");
    }

    #[test]
    fn shared_between_threads() {
        fn f<T: Send + Sync>() {}
        f::<CollisionModel>();
        f::<RobotModel>();
    }
}
