//! Small fixed-size 3-D algebra generic over the scalar (`f64` or a dual number).
//!
//! nalgebra's matrices need `PartialEq` scalars, which `num_dual::DualNum` does not promise, so the
//! kinematic core uses plain arrays. Rotation matrices are row-major: `m[i][j]` is row `i`, column `j`.
use num_dual::DualNum;
use serde::{Deserialize, Serialize};

/// A 3-vector.
pub type V3<D> = [D; 3];
/// A row-major 3x3 matrix.
pub type M3<D> = [[D; 3]; 3];

/// The one tolerance on rotation matrices read from files or given by users, used by every check
/// (contact placements, occupancy frames): [`rotation_deviation`] must not exceed it. Hand-written
/// JSON carries about 6 digits.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// How far `r` is from a proper rotation: the largest of `max |R^T R - I|` (entrywise) and
/// `|det R - 1|` (a reflection has `det = -1`, so it deviates by 2). NaN entries give NaN.
pub fn rotation_deviation(r: &M3<f64>) -> f64 {
    let mut dev: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            let s: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
            let e = if i == j { 1.0 } else { 0.0 };
            dev = dev.max((s - e).abs());
        }
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    let d = (det - 1.0).abs();
    if dev.is_nan() || d.is_nan() {
        return f64::NAN;
    }
    dev.max(d)
}

/// The scalar bound used throughout the model code.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

#[inline]
pub(crate) fn c<D: Scalar>(x: f64) -> D {
    D::from(x)
}

/// `a + b`.
#[inline]
pub fn add<D: Scalar>(a: &V3<D>, b: &V3<D>) -> V3<D> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// `a - b`.
#[inline]
pub fn sub<D: Scalar>(a: &V3<D>, b: &V3<D>) -> V3<D> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// `s a`.
#[inline]
pub fn scale<D: Scalar>(a: &V3<D>, s: D) -> V3<D> {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// `a . b`.
#[inline]
pub fn dot<D: Scalar>(a: &V3<D>, b: &V3<D>) -> D {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// `a x b`.
#[inline]
pub fn cross<D: Scalar>(a: &V3<D>, b: &V3<D>) -> V3<D> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// `m v`.
#[inline]
pub fn mv<D: Scalar>(m: &M3<D>, v: &V3<D>) -> V3<D> {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}
/// `m^T v`.
#[inline]
pub fn mtv<D: Scalar>(m: &M3<D>, v: &V3<D>) -> V3<D> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
/// `a b`.
#[inline]
pub fn mm<D: Scalar>(a: &M3<D>, b: &M3<D>) -> M3<D> {
    let mut r = [[c::<D>(0.0); 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}
/// `a^T`.
#[inline]
pub fn transpose<D: Scalar>(a: &M3<D>) -> M3<D> {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}
/// The identity matrix.
#[inline]
pub fn identity<D: Scalar>() -> M3<D> {
    let (o, z) = (c::<D>(1.0), c::<D>(0.0));
    [[o, z, z], [z, o, z], [z, z, o]]
}
/// Lifts an `f64` vector to the scalar type.
#[inline]
pub fn lift_v<D: Scalar>(v: &V3<f64>) -> V3<D> {
    [c(v[0]), c(v[1]), c(v[2])]
}
/// Lifts an `f64` matrix to the scalar type.
#[inline]
pub fn lift_m<D: Scalar>(m: &M3<f64>) -> M3<D> {
    [lift_v(&m[0]), lift_v(&m[1]), lift_v(&m[2])]
}

/// Rotation matrix from URDF roll-pitch-yaw: `Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy_to_matrix(rpy: &V3<f64>) -> M3<f64> {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// Roll-pitch-yaw of a rotation matrix (inverse of [`rpy_to_matrix`], pitch in `[-pi/2, pi/2]`).
pub fn matrix_to_rpy(m: &M3<f64>) -> V3<f64> {
    let pitch = (-m[2][0]).clamp(-1.0, 1.0).asin();
    if m[2][0].abs() < 1.0 - 1e-12 {
        [m[2][1].atan2(m[2][2]), pitch, m[1][0].atan2(m[0][0])]
    } else {
        // Gimbal lock: put everything in yaw.
        [0.0, pitch, (-m[0][1]).atan2(m[1][1])]
    }
}

/// Rotation about a unit axis by `angle` (Rodrigues), generic.
#[inline]
pub fn axis_angle<D: Scalar>(axis: &V3<f64>, angle: D) -> M3<D> {
    let (s, co) = angle.sin_cos();
    let t = c::<D>(1.0) - co;
    let (x, y, z) = (axis[0], axis[1], axis[2]);
    [
        [co + t * (x * x), t * (x * y) - s * z, t * (x * z) + s * y],
        [t * (x * y) + s * z, co + t * (y * y), t * (y * z) - s * x],
        [t * (x * z) - s * y, t * (y * z) + s * x, co + t * (z * z)],
    ]
}

/// Rotation matrix of a unit quaternion `(x, y, z, w)`, generic.
#[inline]
pub fn quat_to_matrix<D: Scalar>(x: D, y: D, z: D, w: D) -> M3<D> {
    let two = c::<D>(2.0);
    let one = c::<D>(1.0);
    [
        [
            one - two * (y * y + z * z),
            two * (x * y - z * w),
            two * (x * z + y * w),
        ],
        [
            two * (x * y + z * w),
            one - two * (x * x + z * z),
            two * (y * z - x * w),
        ],
        [
            two * (x * z - y * w),
            two * (y * z + x * w),
            one - two * (x * x + y * y),
        ],
    ]
}

/// Unit quaternion `(x, y, z, w)` of a rotation matrix.
pub fn matrix_to_quat(m: &M3<f64>) -> [f64; 4] {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
            0.25 * s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[2][1] - m[1][2]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
            (m[0][2] - m[2][0]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
            (m[1][0] - m[0][1]) / s,
        ]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Rotation matrix `exp([w]x)` of a rotation vector (f64).
pub fn exp_so3(w: &V3<f64>) -> M3<f64> {
    let th = dot(w, w).sqrt();
    if th < 1e-300 {
        return identity();
    }
    axis_angle(&[w[0] / th, w[1] / th, w[2] / th], th)
}

/// A rigid placement (rotation, translation): maps a point `x` of the child frame to `R x + p` in the
/// parent frame, as Pinocchio's `SE3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement<D = f64> {
    /// Rotation matrix (row-major).
    pub rotation: M3<D>,
    /// Translation.
    pub translation: V3<D>,
}

impl<D: Scalar> Placement<D> {
    /// The identity placement.
    #[inline]
    pub fn identity() -> Self {
        Self {
            rotation: identity(),
            translation: [c(0.0); 3],
        }
    }
    /// `self * other`.
    #[inline]
    pub fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: mm(&self.rotation, &other.rotation),
            translation: add(&mv(&self.rotation, &other.translation), &self.translation),
        }
    }
    /// `self^-1 * other`.
    #[inline]
    pub fn inv_compose(&self, other: &Self) -> Self {
        let rt = transpose(&self.rotation);
        Self {
            rotation: mm(&rt, &other.rotation),
            translation: mv(&rt, &sub(&other.translation, &self.translation)),
        }
    }
    /// The image of a point.
    #[inline]
    pub fn act(&self, x: &V3<D>) -> V3<D> {
        add(&mv(&self.rotation, x), &self.translation)
    }
    /// The point expressed in this frame: `R^T (x - p)`.
    #[inline]
    pub fn act_inv(&self, x: &V3<D>) -> V3<D> {
        mtv(&self.rotation, &sub(x, &self.translation))
    }
}

impl Placement<f64> {
    /// From URDF `xyz` and `rpy`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self {
            rotation: rpy_to_matrix(&rpy),
            translation: xyz,
        }
    }
    /// A pure translation.
    pub fn from_translation(xyz: [f64; 3]) -> Self {
        Self {
            rotation: identity(),
            translation: xyz,
        }
    }
    /// Lifts to another scalar.
    #[inline]
    pub fn lift<D: Scalar>(&self) -> Placement<D> {
        Placement {
            rotation: lift_m(&self.rotation),
            translation: lift_v(&self.translation),
        }
    }
    /// Whether the rotation is exactly the identity (lets kinematics skip a product).
    pub fn has_identity_rotation(&self) -> bool {
        self.rotation == identity::<f64>()
    }
    /// Translation as an nalgebra vector.
    pub fn translation_vector(&self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::from(self.translation)
    }
    /// Rotation as an nalgebra matrix.
    pub fn rotation_matrix(&self) -> nalgebra::Matrix3<f64> {
        let r = &self.rotation;
        nalgebra::Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }
}

/// Real part of a generic vector.
pub fn re_v<D: Scalar>(v: &V3<D>) -> V3<f64> {
    [v[0].re(), v[1].re(), v[2].re()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trip_and_quaternion() {
        // Exact algebra up to rounding: 1e-12.
        let rpy = [0.3, -0.7, 2.1];
        let m = rpy_to_matrix(&rpy);
        let back = matrix_to_rpy(&m);
        for i in 0..3 {
            assert!((back[i] - rpy[i]).abs() < 1e-12);
        }
        let q = matrix_to_quat(&m);
        let m2 = quat_to_matrix(q[0], q[1], q[2], q[3]);
        for i in 0..3 {
            for j in 0..3 {
                assert!((m[i][j] - m2[i][j]).abs() < 1e-12);
            }
        }
        let a = axis_angle(&[0.0, 0.0, 1.0], 0.4_f64);
        assert!((a[0][1] + 0.4_f64.sin()).abs() < 1e-15);
    }
}
