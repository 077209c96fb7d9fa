//! Kinematic algorithms as free functions over `(&RobotModel, &mut RobotData, q)`, as Pinocchio:
//! forward kinematics, frame placements, centre of mass (CoM), CoM Jacobian, frame Jacobians
//! (world-aligned and local), the centroidal momentum matrix `A_g(q)` of thesis eq. (4.3) with
//! `h_g = A_g(q) v`, and the CoM expressed in any frame (thesis §4.3.2.2).
//!
//! The `f64` functions write into [`RobotData`] and do not allocate. The `*_generic` functions take
//! any scalar `D: DualNum<Primitive = f64> + Copy`, so dual numbers pass through them (they allocate
//! their per-body placements). Both run the same generic core, so they agree to the last bit.
//!
//! Jacobians follow the velocity convention of [`crate::model`]: base twist in the base frame, rows
//! `[linear; angular]`. A world-aligned frame Jacobian gives the velocity of the frame origin and the
//! angular velocity in world axes (Pinocchio's `LOCAL_WORLD_ALIGNED`); a local one gives both in the
//! frame's own axes (`LOCAL`).
// Fixed 3x3 index loops read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3xX, Matrix6xX, Vector6};
use serde::{Deserialize, Serialize};

use crate::model::spatial::{self, M3, Placement, Scalar, V3, add, cross, dot, mv, scale, sub};
use crate::model::{JointKind, ModelError, RobotData, RobotModel};

/// In which axes a frame Jacobian is expressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ReferenceFrame {
    /// Velocity of the frame origin and angular velocity, both in world axes.
    WorldAligned,
    /// Both in the frame's own axes.
    Local,
}

#[inline]
fn rotate_elementary<D: Scalar>(r: &mut M3<D>, k: usize, s: D, co: D) {
    // r <- r * R_k(theta), acting on the columns of r.
    let (i, j) = match k {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    for row in r.iter_mut() {
        let (a, b) = (row[i], row[j]);
        row[i] = a * co + b * s;
        row[j] = b * co - a * s;
    }
}

/// Forward kinematics core: body placements in the world for any scalar.
pub(crate) fn fk_core<D: Scalar>(model: &RobotModel, q: &[D], out: &mut [Placement<D>]) {
    for (i, j) in model.joints.iter().enumerate() {
        let base: Placement<D> = match j.parent {
            None => j.placement.lift(),
            Some(p) => {
                let pp = out[p];
                if j.identity_rotation {
                    Placement {
                        rotation: pp.rotation,
                        translation: pp.act(&spatial::lift_v(&j.placement.translation)),
                    }
                } else {
                    pp.compose(&j.placement.lift())
                }
            }
        };
        out[i] = match j.kind {
            JointKind::Anchor => base,
            JointKind::FreeFlyer => {
                let qi = &q[j.idx_q..j.idx_q + 7];
                let m = Placement {
                    rotation: spatial::quat_to_matrix(qi[3], qi[4], qi[5], qi[6]),
                    translation: [qi[0], qi[1], qi[2]],
                };
                base.compose(&m)
            }
            JointKind::Revolute { axis, .. } => {
                let mut r = base;
                match j.elementary {
                    Some((k, sign)) => {
                        let (s, co) = q[j.idx_q].sin_cos();
                        rotate_elementary(&mut r.rotation, k, s * sign, co);
                    }
                    None => {
                        r.rotation =
                            spatial::mm(&r.rotation, &spatial::axis_angle(&axis, q[j.idx_q]))
                    }
                }
                r
            }
            JointKind::Prismatic { axis } => {
                let mut r = base;
                let d = mv(&r.rotation, &spatial::lift_v(&axis));
                r.translation = add(&r.translation, &scale(&d, q[j.idx_q]));
                r
            }
        };
    }
}

/// Forward kinematics: fills `data.body_placements` and the world joint axes.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] when `q.len() != model.nq`.
pub fn forward_kinematics(
    model: &RobotModel,
    data: &mut RobotData,
    q: &[f64],
) -> Result<(), ModelError> {
    model.check_q(q)?;
    fk_core(model, q, &mut data.body_placements);
    for (i, j) in model.joints.iter().enumerate() {
        let r = &data.body_placements[i].rotation;
        data.joint_axes[i] = match (j.kind, j.elementary) {
            (_, Some((k, s))) => [r[0][k] * s, r[1][k] * s, r[2][k] * s],
            (JointKind::Revolute { axis, .. } | JointKind::Prismatic { axis }, None) => {
                mv(r, &axis)
            }
            _ => [0.0; 3],
        };
    }
    Ok(())
}

/// Frame placements from the body placements of the last [`forward_kinematics`].
pub fn update_frame_placements(model: &RobotModel, data: &mut RobotData) {
    for (f, out) in model.frames.iter().zip(data.frame_placements.iter_mut()) {
        *out = data.body_placements[f.body].compose(&f.placement);
    }
}

/// Placement of one frame from the body placements of the last [`forward_kinematics`].
pub fn frame_placement(model: &RobotModel, data: &RobotData, frame: usize) -> Placement {
    let f = &model.frames[frame];
    data.body_placements[f.body].compose(&f.placement)
}

/// Fills `data.body_coms` and `data.com` from the body placements of the last forward kinematics.
pub(crate) fn fill_com(model: &RobotModel, data: &mut RobotData) {
    let mut acc = [0.0; 3];
    for (i, b) in model.bodies.iter().enumerate() {
        let c = data.body_placements[i].act(&b.inertia.com);
        data.body_coms[i] = c;
        acc = add(&acc, &scale(&c, b.inertia.mass));
    }
    data.com = scale(&acc, 1.0 / data.mass);
}

/// Centre of mass in the world (runs forward kinematics). Also stored in `data.com`.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn center_of_mass(
    model: &RobotModel,
    data: &mut RobotData,
    q: &[f64],
) -> Result<V3<f64>, ModelError> {
    forward_kinematics(model, data, q)?;
    fill_com(model, data);
    Ok(data.com)
}

pub(crate) fn subtree_first_moments(model: &RobotModel, data: &mut RobotData) {
    for (i, b) in model.bodies.iter().enumerate() {
        data.sub_mass[i] = b.inertia.mass;
        data.sub_first[i] = scale(&data.body_coms[i], b.inertia.mass);
    }
    for i in (1..model.bodies.len()).rev() {
        if let Some(p) = model.joints[i].parent {
            data.sub_mass[p] += data.sub_mass[i];
            data.sub_first[p] = add(&data.sub_first[p], &data.sub_first[i]);
        }
    }
}

fn col3(m: &M3<f64>, k: usize) -> V3<f64> {
    [m[0][k], m[1][k], m[2][k]]
}

/// CoM Jacobian `J_com` (3 x nv) such that `dc/dt = J_com v` (runs forward kinematics and the CoM).
/// The columns are built from subtree masses: a revolute joint of world axis `a` at `p` contributes
/// `a x (m_sub (c_sub - p)) / M`.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn com_jacobian<'a>(
    model: &RobotModel,
    data: &'a mut RobotData,
    q: &[f64],
) -> Result<&'a Matrix3xX<f64>, ModelError> {
    forward_kinematics(model, data, q)?;
    Ok(update_com_jacobian(model, data))
}

/// [`com_jacobian`] from the body placements of the last [`forward_kinematics`] (fills `data.com`
/// too), so that several quantities at one configuration share one forward pass.
pub fn update_com_jacobian<'a>(model: &RobotModel, data: &'a mut RobotData) -> &'a Matrix3xX<f64> {
    fill_com(model, data);
    subtree_first_moments(model, data);
    let inv_m = 1.0 / data.mass;
    for (i, j) in model.joints.iter().enumerate() {
        let a = data.joint_axes[i];
        let iv = j.idx_v;
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                let r = data.body_placements[i].rotation;
                let p = data.body_placements[i].translation;
                let ms = data.sub_mass[i] * inv_m;
                let d = sub(&scale(&data.sub_first[i], inv_m), &scale(&p, ms));
                for k in 0..3 {
                    let e = col3(&r, k);
                    let lin = scale(&e, ms);
                    let ang = cross(&e, &d);
                    for row in 0..3 {
                        data.com_jacobian[(row, iv + k)] = lin[row];
                        data.com_jacobian[(row, iv + 3 + k)] = ang[row];
                    }
                }
            }
            JointKind::Revolute { .. } => {
                let p = data.body_placements[i].translation;
                let d = sub(&data.sub_first[i], &scale(&p, data.sub_mass[i]));
                let col = scale(&cross(&a, &d), inv_m);
                for row in 0..3 {
                    data.com_jacobian[(row, iv)] = col[row];
                }
            }
            JointKind::Prismatic { .. } => {
                let col = scale(&a, data.sub_mass[i] * inv_m);
                for row in 0..3 {
                    data.com_jacobian[(row, iv)] = col[row];
                }
            }
        }
    }
    &data.com_jacobian
}

/// Jacobian of a frame (6 x nv, rows `[linear; angular]`), by the column construction along the
/// chain from the frame's body to the root; other columns are zero. Runs forward kinematics.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length; [`ModelError::UnknownFrame`] for a frame
/// index out of range.
pub fn frame_jacobian<'a>(
    model: &RobotModel,
    data: &'a mut RobotData,
    q: &[f64],
    frame: usize,
    reference: ReferenceFrame,
) -> Result<&'a Matrix6xX<f64>, ModelError> {
    if frame >= model.frames.len() {
        return Err(ModelError::UnknownFrame {
            name: format!("#{frame}"),
        });
    }
    forward_kinematics(model, data, q)?;
    update_frame_jacobian(model, data, frame, reference)
}

/// [`frame_jacobian`] from the body placements of the last [`forward_kinematics`] (written into
/// `data.frame_jacobian`).
///
/// # Errors
/// [`ModelError::UnknownFrame`] for a frame index out of range.
pub fn update_frame_jacobian<'a>(
    model: &RobotModel,
    data: &'a mut RobotData,
    frame: usize,
    reference: ReferenceFrame,
) -> Result<&'a Matrix6xX<f64>, ModelError> {
    if frame >= model.frames.len() {
        return Err(ModelError::UnknownFrame {
            name: format!("#{frame}"),
        });
    }
    let of = frame_placement(model, data, frame);
    let pf = of.translation;
    let rt = spatial::transpose(&of.rotation);
    let local = reference == ReferenceFrame::Local;
    let jac = &mut data.frame_jacobian;
    jac.fill(0.0);
    let mut set = |c: usize, lin: V3<f64>, ang: V3<f64>| {
        let (lin, ang) = if local {
            (mv(&rt, &lin), mv(&rt, &ang))
        } else {
            (lin, ang)
        };
        for r in 0..3 {
            jac[(r, c)] = lin[r];
            jac[(r + 3, c)] = ang[r];
        }
    };
    let mut b = Some(model.frames[frame].body);
    while let Some(i) = b {
        let j = &model.joints[i];
        let pl = &data.body_placements[i];
        let a = data.joint_axes[i];
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                let d = sub(&pf, &pl.translation);
                for k in 0..3 {
                    let e = col3(&pl.rotation, k);
                    set(j.idx_v + k, e, [0.0; 3]);
                    set(j.idx_v + 3 + k, cross(&e, &d), e);
                }
            }
            JointKind::Revolute { .. } => set(j.idx_v, cross(&a, &sub(&pf, &pl.translation)), a),
            JointKind::Prismatic { .. } => set(j.idx_v, a, [0.0; 3]),
        }
        b = j.parent;
    }
    Ok(&data.frame_jacobian)
}

/// Centroidal momentum matrix `A_g(q)` (6 x nv, thesis eq. 4.3): `h_g = A_g v` stacks the linear
/// momentum and the angular momentum about the CoM. Each column is the momentum of the subtree moved
/// by that velocity coordinate, from subtree composite inertias about the world origin. Runs forward
/// kinematics and the CoM.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn centroidal_momentum_matrix<'a>(
    model: &RobotModel,
    data: &'a mut RobotData,
    q: &[f64],
) -> Result<&'a Matrix6xX<f64>, ModelError> {
    forward_kinematics(model, data, q)?;
    Ok(update_centroidal_momentum_matrix(model, data))
}

/// [`centroidal_momentum_matrix`] from the body placements of the last [`forward_kinematics`] (fills
/// `data.com` too).
pub fn update_centroidal_momentum_matrix<'a>(
    model: &RobotModel,
    data: &'a mut RobotData,
) -> &'a Matrix6xX<f64> {
    fill_com(model, data);
    subtree_first_moments(model, data);
    // Rotational inertia of each subtree about the world origin, world axes.
    for (i, b) in model.bodies.iter().enumerate() {
        let r = &data.body_placements[i].rotation;
        let c = data.body_coms[i];
        let m = b.inertia.mass;
        let mut iw = spatial::mm(
            &spatial::mm(r, &b.inertia.rotational),
            &spatial::transpose(r),
        );
        let c2 = spatial::dot(&c, &c);
        for (a, row) in iw.iter_mut().enumerate() {
            for (k, x) in row.iter_mut().enumerate() {
                *x += m * (if a == k { c2 } else { 0.0 } - c[a] * c[k]);
            }
        }
        data.sub_inertia[i] = iw;
    }
    for i in (1..model.bodies.len()).rev() {
        if let Some(p) = model.joints[i].parent {
            let child = data.sub_inertia[i];
            for a in 0..3 {
                for k in 0..3 {
                    data.sub_inertia[p][a][k] += child[a][k];
                }
            }
        }
    }
    let com = data.com;
    let ag = &mut data.ag;
    for (i, j) in model.joints.iter().enumerate() {
        let (m, s, iw) = (data.sub_mass[i], data.sub_first[i], data.sub_inertia[i]);
        // Momentum of the subtree for a twist (v_o, w) given at the world origin.
        let mut put = |col: usize, v_o: V3<f64>, w: V3<f64>| {
            let l = add(&scale(&v_o, m), &cross(&w, &s));
            let k_o = add(&cross(&s, &v_o), &mv(&iw, &w));
            let k_g = sub(&k_o, &cross(&com, &l));
            for r in 0..3 {
                ag[(r, col)] = l[r];
                ag[(r + 3, col)] = k_g[r];
            }
        };
        let pl = &data.body_placements[i];
        let a = data.joint_axes[i];
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                for k in 0..3 {
                    let e = col3(&pl.rotation, k);
                    put(j.idx_v + k, e, [0.0; 3]);
                    put(j.idx_v + 3 + k, cross(&pl.translation, &e), e);
                }
            }
            JointKind::Revolute { .. } => put(j.idx_v, cross(&pl.translation, &a), a),
            JointKind::Prismatic { .. } => put(j.idx_v, a, [0.0; 3]),
        }
    }
    &data.ag
}

/// Centroidal momentum `h_g = A_g(q) v` (linear; angular about the CoM), stored in `data.hg`.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` or `v` length.
pub fn centroidal_momentum(
    model: &RobotModel,
    data: &mut RobotData,
    q: &[f64],
    v: &[f64],
) -> Result<Vector6<f64>, ModelError> {
    if v.len() != model.nv {
        return Err(ModelError::DimensionMismatch {
            what: "v",
            expected: model.nv,
            got: v.len(),
        });
    }
    centroidal_momentum_matrix(model, data, q)?;
    let mut h = Vector6::zeros();
    for (c, &vc) in v.iter().enumerate() {
        for r in 0..6 {
            h[r] += data.ag[(r, c)] * vc;
        }
    }
    data.hg = h;
    Ok(h)
}

/// The CoM expressed in a frame: `R_f^T (c - p_f)` (runs forward kinematics).
///
/// # Errors
/// [`ModelError::DimensionMismatch`], [`ModelError::UnknownFrame`].
pub fn com_in_frame(
    model: &RobotModel,
    data: &mut RobotData,
    q: &[f64],
    frame: usize,
) -> Result<V3<f64>, ModelError> {
    if frame >= model.frames.len() {
        return Err(ModelError::UnknownFrame {
            name: format!("#{frame}"),
        });
    }
    let c = center_of_mass(model, data, q)?;
    Ok(frame_placement(model, data, frame).act_inv(&c))
}

/// Body placements for any scalar (allocates).
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn forward_kinematics_generic<D: Scalar>(
    model: &RobotModel,
    q: &[D],
) -> Result<Vec<Placement<D>>, ModelError> {
    model.check_q(q)?;
    let mut out = vec![Placement::<D>::identity(); model.bodies.len()];
    fk_core(model, q, &mut out);
    Ok(out)
}

/// Centre of mass for any scalar.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on a wrong `q` length.
pub fn center_of_mass_generic<D: Scalar>(model: &RobotModel, q: &[D]) -> Result<V3<D>, ModelError> {
    let omi = forward_kinematics_generic(model, q)?;
    let mut acc = [D::from(0.0); 3];
    for (b, pl) in model.bodies.iter().zip(&omi) {
        let c = pl.act(&spatial::lift_v(&b.inertia.com));
        acc = add(&acc, &scale(&c, D::from(b.inertia.mass)));
    }
    Ok(scale(&acc, D::from(1.0 / model.total_mass())))
}

/// Placement of a frame for any scalar.
///
/// # Errors
/// [`ModelError::DimensionMismatch`], [`ModelError::UnknownFrame`].
pub fn frame_placement_generic<D: Scalar>(
    model: &RobotModel,
    q: &[D],
    frame: usize,
) -> Result<Placement<D>, ModelError> {
    let f = model
        .frames
        .get(frame)
        .ok_or_else(|| ModelError::UnknownFrame {
            name: format!("#{frame}"),
        })?;
    let omi = forward_kinematics_generic(model, q)?;
    Ok(omi[f.body].compose(&f.placement.lift()))
}

/// CoM expressed in a frame, for any scalar (the occupancy cost's argument, thesis §4.3.2.2).
///
/// # Errors
/// [`ModelError::DimensionMismatch`], [`ModelError::UnknownFrame`].
pub fn com_in_frame_generic<D: Scalar>(
    model: &RobotModel,
    q: &[D],
    frame: usize,
) -> Result<V3<D>, ModelError> {
    let c = center_of_mass_generic(model, q)?;
    Ok(frame_placement_generic(model, q, frame)?.act_inv(&c))
}

/// `q ⊕ v dt`: joints add `v dt`; the base moves by `p += R v_lin dt`, `R <- R exp(w dt)` (a
/// retraction with the same first derivative as Pinocchio's `integrate`, so finite differences along
/// it give the Jacobians of the local base-twist convention).
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on wrong lengths.
pub fn integrate(
    model: &RobotModel,
    q: &[f64],
    v: &[f64],
    dt: f64,
    out: &mut [f64],
) -> Result<(), ModelError> {
    model.check_q(q)?;
    model.check_q(out)?;
    if v.len() != model.nv {
        return Err(ModelError::DimensionMismatch {
            what: "v",
            expected: model.nv,
            got: v.len(),
        });
    }
    for j in &model.joints {
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                let (iq, iv) = (j.idx_q, j.idx_v);
                let r = spatial::quat_to_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]);
                let dp = mv(&r, &[v[iv] * dt, v[iv + 1] * dt, v[iv + 2] * dt]);
                let rn = spatial::mm(
                    &r,
                    &spatial::exp_so3(&[v[iv + 3] * dt, v[iv + 4] * dt, v[iv + 5] * dt]),
                );
                let qu = spatial::matrix_to_quat(&rn);
                for k in 0..3 {
                    out[iq + k] = q[iq + k] + dp[k];
                }
                // Keep the quaternion in the hemisphere of the input, so small steps stay small.
                let dotq: f64 = (0..4).map(|k| qu[k] * q[iq + 3 + k]).sum();
                let sgn = if dotq < 0.0 { -1.0 } else { 1.0 };
                for k in 0..4 {
                    out[iq + 3 + k] = sgn * qu[k];
                }
            }
            _ => out[j.idx_q] = q[j.idx_q] + v[j.idx_v] * dt,
        }
    }
    Ok(())
}

/// `[v1; w1] x [v2; w2]` for spatial motion vectors (Featherstone's `crm`): `(w1 x v2 + v1 x w2, w1 x w2)`.
#[inline]
fn motion_cross(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    let (v1, w1) = ([a[0], a[1], a[2]], [a[3], a[4], a[5]]);
    let (v2, w2) = ([b[0], b[1], b[2]], [b[3], b[4], b[5]]);
    let l = add(&cross(&w1, &v2), &cross(&v1, &w2));
    let r = cross(&w1, &w2);
    [l[0], l[1], l[2], r[0], r[1], r[2]]
}

/// Velocity and classical acceleration of the point `x` (world) of a body of spatial velocity `vel`
/// and spatial acceleration `acc` (world axes, at the world origin): `x_dot = v_O + w x x`,
/// `x_ddot = a_O + alpha x x + w x x_dot`.
#[inline]
fn point_motion(vel: &[f64; 6], acc: &[f64; 6], x: &V3<f64>) -> (V3<f64>, V3<f64>) {
    let w = [vel[3], vel[4], vel[5]];
    let xd = add(&[vel[0], vel[1], vel[2]], &cross(&w, x));
    let xdd = add(
        &add(
            &[acc[0], acc[1], acc[2]],
            &cross(&[acc[3], acc[4], acc[5]], x),
        ),
        &cross(&w, &xd),
    );
    (xd, xdd)
}

/// Velocity-level forward pass (the first pass of RNEA with zero joint accelerations): fills
/// `data.body_velocities` and `data.body_bias_accelerations` from the body placements and joint axes
/// of the last [`forward_kinematics`] and the velocity `v`. Spatial vectors `[v_O; w]` in world axes at
/// the world origin: a joint of motion subspace `S` (revolute about axis `a` through `p`:
/// `S = (p x a, a)`) adds `S q_dot` to its parent's velocity and `V x S q_dot` to its bias acceleration
/// (the axis moves with the parent). The free-flyer's local twist has no bias: `d/dt (R v) = R v_dot`
/// for the spatial (origin-based) velocity of the base. With these, the classical acceleration of any
/// body point is `J a + J̇ v` with `J̇ v` from [`frame_motion`], [`com_motion`] and
/// [`centroidal_momentum_motion`].
///
/// # Errors
/// [`ModelError::DimensionMismatch`] when `v.len() != model.nv`.
pub fn update_velocities(
    model: &RobotModel,
    data: &mut RobotData,
    v: &[f64],
) -> Result<(), ModelError> {
    if v.len() != model.nv {
        return Err(ModelError::DimensionMismatch {
            what: "v",
            expected: model.nv,
            got: v.len(),
        });
    }
    for (i, j) in model.joints.iter().enumerate() {
        let (mut vel, mut acc) = match j.parent {
            None => ([0.0; 6], [0.0; 6]),
            Some(p) => (data.body_velocities[p], data.body_bias_accelerations[p]),
        };
        let pl = &data.body_placements[i];
        let a = data.joint_axes[i];
        let joint = match j.kind {
            JointKind::Anchor => None,
            JointKind::FreeFlyer => {
                let iv = j.idx_v;
                let w = mv(&pl.rotation, &[v[iv + 3], v[iv + 4], v[iv + 5]]);
                let vo = add(
                    &mv(&pl.rotation, &[v[iv], v[iv + 1], v[iv + 2]]),
                    &cross(&pl.translation, &w),
                );
                // No bias: the base twist is the joint's own coordinate.
                for k in 0..3 {
                    vel[k] += vo[k];
                    vel[3 + k] += w[k];
                }
                None
            }
            JointKind::Revolute { .. } => {
                let qd = v[j.idx_v];
                let l = cross(&pl.translation, &a);
                Some([
                    l[0] * qd,
                    l[1] * qd,
                    l[2] * qd,
                    a[0] * qd,
                    a[1] * qd,
                    a[2] * qd,
                ])
            }
            JointKind::Prismatic { .. } => {
                let qd = v[j.idx_v];
                Some([a[0] * qd, a[1] * qd, a[2] * qd, 0.0, 0.0, 0.0])
            }
        };
        if let Some(s) = joint {
            let c = motion_cross(&vel, &s);
            for k in 0..6 {
                acc[k] += c[k];
                vel[k] += s[k];
            }
        }
        data.body_velocities[i] = vel;
        data.body_bias_accelerations[i] = acc;
    }
    Ok(())
}

/// The motion of a frame origin: its velocity and its acceleration at zero joint accelerations, both
/// `[linear; angular]` in world axes (Pinocchio's `LOCAL_WORLD_ALIGNED` classical quantities), so that
/// the frame acceleration is `J a + bias_acceleration` with `J` the world-aligned frame Jacobian.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMotion {
    /// `J v`: velocity of the frame origin and angular velocity.
    pub velocity: [f64; 6],
    /// `J̇ v`: classical acceleration of the origin and angular acceleration when `a = 0`.
    pub bias_acceleration: [f64; 6],
}

/// [`FrameMotion`] of a frame from the last [`forward_kinematics`] and [`update_velocities`].
///
/// # Errors
/// [`ModelError::UnknownFrame`] for a frame index out of range.
pub fn frame_motion(
    model: &RobotModel,
    data: &RobotData,
    frame: usize,
) -> Result<FrameMotion, ModelError> {
    let f = model
        .frames
        .get(frame)
        .ok_or_else(|| ModelError::UnknownFrame {
            name: format!("#{frame}"),
        })?;
    let x = frame_placement(model, data, frame).translation;
    let (vel, acc) = (
        &data.body_velocities[f.body],
        &data.body_bias_accelerations[f.body],
    );
    let (xd, xdd) = point_motion(vel, acc, &x);
    Ok(FrameMotion {
        velocity: [xd[0], xd[1], xd[2], vel[3], vel[4], vel[5]],
        bias_acceleration: [xdd[0], xdd[1], xdd[2], acc[3], acc[4], acc[5]],
    })
}

/// Velocity and zero-joint-acceleration acceleration (`J_com v`, `J̇_com v`) of the centre of mass, from
/// the last [`forward_kinematics`] and [`update_velocities`] (body centres of mass recomputed here).
pub fn com_motion(model: &RobotModel, data: &RobotData) -> (V3<f64>, V3<f64>) {
    let (mut v, mut a) = ([0.0; 3], [0.0; 3]);
    let mut mass = 0.0;
    for (i, b) in model.bodies.iter().enumerate() {
        let m = b.inertia.mass;
        if m == 0.0 {
            continue;
        }
        let c = data.body_placements[i].act(&b.inertia.com);
        let (cd, cdd) = point_motion(
            &data.body_velocities[i],
            &data.body_bias_accelerations[i],
            &c,
        );
        v = add(&v, &scale(&cd, m));
        a = add(&a, &scale(&cdd, m));
        mass += m;
    }
    (scale(&v, 1.0 / mass), scale(&a, 1.0 / mass))
}

/// Centroidal momentum `h_g = A_g v` (linear; angular about the CoM) and its rate at zero joint
/// accelerations, `Ȧ_g v` (so that `ḣ_g = A_g a + Ȧ_g v`), from the last [`forward_kinematics`] and
/// [`update_velocities`]. The angular rate about the moving CoM `G` is
/// `sum_i m_i (c_i - G) x c_ddot_i + I_i alpha_i + w_i x I_i w_i` (world inertias).
pub fn centroidal_momentum_motion(model: &RobotModel, data: &RobotData) -> ([f64; 6], [f64; 6]) {
    let mut mass = 0.0;
    let mut first = [0.0; 3];
    for (i, b) in model.bodies.iter().enumerate() {
        let c = data.body_placements[i].act(&b.inertia.com);
        first = add(&first, &scale(&c, b.inertia.mass));
        mass += b.inertia.mass;
    }
    let g = scale(&first, 1.0 / mass);
    let (mut h, mut hd) = ([0.0; 6], [0.0; 6]);
    for (i, b) in model.bodies.iter().enumerate() {
        let m = b.inertia.mass;
        if m == 0.0 {
            continue;
        }
        let pl = &data.body_placements[i];
        let (vel, acc) = (&data.body_velocities[i], &data.body_bias_accelerations[i]);
        let c = pl.act(&b.inertia.com);
        let (cd, cdd) = point_motion(vel, acc, &c);
        let w = [vel[3], vel[4], vel[5]];
        let al = [acc[3], acc[4], acc[5]];
        let iw = spatial::mm(
            &spatial::mm(&pl.rotation, &b.inertia.rotational),
            &spatial::transpose(&pl.rotation),
        );
        let r = sub(&c, &g);
        let iww = mv(&iw, &w);
        let k = add(&scale(&cross(&r, &cd), m), &iww);
        let kd = add(
            &add(&scale(&cross(&r, &cdd), m), &mv(&iw, &al)),
            &cross(&w, &iww),
        );
        for j in 0..3 {
            h[j] += m * cd[j];
            h[3 + j] += k[j];
            hd[j] += m * cdd[j];
            hd[3 + j] += kd[j];
        }
    }
    (h, hd)
}

/// `q ⊕ δ` with the exponential map: joints add `δ`; the free-flyer moves by the SE(3) exponential of
/// the base-local twist `δ = (ρ, φ)`, `M <- M exp(δ)`: `R <- R exp(φ)` (as a quaternion product,
/// renormalised) and `p <- p + R V(φ) ρ`, `V(φ) = I + (1 - cos θ)/θ² [φ]x + (θ - sin θ)/θ³ [φ]x²`.
/// A constant body twist `ξ` held for `t` moves the base exactly to `M exp(t ξ)`, and
/// `q ⊕ (v h + a h²/2)` agrees with the motion of velocity `v` and acceleration `a` to second order
/// in `h` (what the whole-body integration relies on).
///
/// # Errors
/// [`ModelError::DimensionMismatch`] on wrong lengths.
pub fn integrate_exponential(
    model: &RobotModel,
    q: &[f64],
    delta: &[f64],
    out: &mut [f64],
) -> Result<(), ModelError> {
    model.check_q(q)?;
    model.check_q(out)?;
    if delta.len() != model.nv {
        return Err(ModelError::DimensionMismatch {
            what: "delta",
            expected: model.nv,
            got: delta.len(),
        });
    }
    for j in &model.joints {
        match j.kind {
            JointKind::Anchor => {}
            JointKind::FreeFlyer => {
                let (iq, iv) = (j.idx_q, j.idx_v);
                let rho = [delta[iv], delta[iv + 1], delta[iv + 2]];
                let phi = [delta[iv + 3], delta[iv + 4], delta[iv + 5]];
                let th2 = dot(&phi, &phi);
                let th = th2.sqrt();
                // (1 - cos θ)/θ², (θ - sin θ)/θ³ and sin(θ/2)/θ, by their series below 1e-4 rad.
                let (c1, c2, sh) = if th < 1e-4 {
                    (0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0, 0.5 - th2 / 48.0)
                } else {
                    (
                        (1.0 - th.cos()) / th2,
                        (th - th.sin()) / (th2 * th),
                        (0.5 * th).sin() / th,
                    )
                };
                let pxr = cross(&phi, &rho);
                let vr = add(&add(&rho, &scale(&pxr, c1)), &scale(&cross(&phi, &pxr), c2));
                let (x, y, z, w) = (q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]);
                let r = spatial::quat_to_matrix(x, y, z, w);
                let dp = mv(&r, &vr);
                for k in 0..3 {
                    out[iq + k] = q[iq + k] + dp[k];
                }
                // q <- q ⊗ (sin(θ/2) φ/θ, cos(θ/2)).
                let (ex, ey, ez, ew) = (sh * phi[0], sh * phi[1], sh * phi[2], (0.5 * th).cos());
                let nq = [
                    w * ex + x * ew + y * ez - z * ey,
                    w * ey - x * ez + y * ew + z * ex,
                    w * ez + x * ey - y * ex + z * ew,
                    w * ew - x * ex - y * ey - z * ez,
                ];
                let n = (nq[0] * nq[0] + nq[1] * nq[1] + nq[2] * nq[2] + nq[3] * nq[3]).sqrt();
                for k in 0..4 {
                    out[iq + 3 + k] = nq[k] / n;
                }
            }
            _ => out[j.idx_q] = q[j.idx_q] + delta[j.idx_v],
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The f64 hot paths must not allocate once `RobotData` exists: a counting allocator (per
    //! thread, so parallel tests do not interfere) checks it.
    use super::*;
    use crate::collision::{CollisionData, CollisionModel, CollisionSettings};
    use crate::model::HumanoidPreset;

    use crate::test_alloc::allocations;

    #[test]
    fn hot_paths_do_not_allocate() {
        let m = RobotModel::builtin(HumanoidPreset::Talos).expect("builtin");
        let q = m
            .reference_configuration("half_sitting")
            .expect("hs")
            .to_vec();
        let v = vec![0.1; m.nv];
        let mut d = RobotData::new(&m);
        let foot = m.frame_id("left_foot").expect("frame");
        let cm = CollisionModel::new(&m, &CollisionSettings::default()).expect("cm");
        let mut cd = CollisionData::new(&m, &cm);
        let n = allocations(|| {
            center_of_mass(&m, &mut d, &q).expect("com");
            com_jacobian(&m, &mut d, &q).expect("jcom");
            frame_jacobian(&m, &mut d, &q, foot, ReferenceFrame::Local).expect("J");
            centroidal_momentum(&m, &mut d, &q, &v).expect("h");
            com_in_frame(&m, &mut d, &q, foot).expect("cf");
            update_frame_placements(&m, &mut d);
            cm.in_collision(&m, &mut cd, &q).expect("collision");
        });
        assert_eq!(n, 0);
        // The counter does see allocations.
        assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
    }
}
