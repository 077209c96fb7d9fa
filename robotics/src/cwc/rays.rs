//! Generator rays of the linearized CWC.
use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::CwcError;
use crate::contact::{ContactPhase, FrictionCone};

/// The contact points of a phase and the 6-D generator rays `(r, p x r)` of its linearized CWC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WrenchRays {
    /// Contact points (world, m).
    pub points: Vec<[f64; 3]>,
    /// Cone frames (world), columns t1, t2, n, stored as rows of the transposed matrix.
    pub frames: Vec<[[f64; 3]; 3]>,
    /// Friction coefficients per point.
    pub mu: Vec<f64>,
    /// Rays per friction cone.
    pub rays_per_cone: usize,
    /// The rays, `rays_per_cone` per point in point order, each normalised to unit length.
    pub rays: Vec<[f64; 6]>,
}

impl WrenchRays {
    /// Rays of a validated phase with `rays_per_cone` (>= 3) rays per point.
    ///
    /// # Errors
    /// [`CwcError::NoContacts`], [`CwcError::Contact`] (invalid contact data), or
    /// [`CwcError::InvalidParameter`] for fewer than 3 rays.
    pub fn from_phase(phase: &ContactPhase, rays_per_cone: usize) -> Result<Self, CwcError> {
        if phase.contacts.is_empty() {
            return Err(CwcError::NoContacts);
        }
        phase.validate_contacts(0)?;
        Self::from_cones(&phase.friction_cones(), rays_per_cone)
    }

    /// Rays of explicit friction cones.
    ///
    /// # Errors
    /// [`CwcError::NoContacts`] for an empty list, [`CwcError::InvalidParameter`] for fewer than 3 rays or a
    /// bad mu, [`CwcError::NonFinite`] for a NaN point.
    pub fn from_cones(cones: &[FrictionCone], rays_per_cone: usize) -> Result<Self, CwcError> {
        if cones.is_empty() {
            return Err(CwcError::NoContacts);
        }
        if rays_per_cone < 3 {
            return Err(CwcError::InvalidParameter {
                field: "rays_per_cone",
                value: rays_per_cone as f64,
                reason: "a pyramid needs at least 3 rays",
            });
        }
        let mut out = Self {
            points: Vec::new(),
            frames: Vec::new(),
            mu: Vec::new(),
            rays_per_cone,
            rays: Vec::with_capacity(cones.len() * rays_per_cone),
        };
        for c in cones {
            if !(c.mu.is_finite() && c.mu > 0.0) {
                return Err(CwcError::InvalidParameter {
                    field: "mu",
                    value: c.mu,
                    reason: "must be finite and > 0",
                });
            }
            if c.point
                .iter()
                .chain(c.rotation.iter())
                .any(|v| !v.is_finite())
            {
                return Err(CwcError::NonFinite {
                    what: "contact point or frame",
                });
            }
            out.points.push(c.point.into());
            let rt = c.rotation.transpose();
            out.frames
                .push(std::array::from_fn(|i| std::array::from_fn(|j| rt[(i, j)])));
            out.mu.push(c.mu);
            for r in c.pyramid_rays(rays_per_cone) {
                let w = wrench(&c.point, &r);
                let w = w / w.norm();
                out.rays.push(w.into());
            }
        }
        Ok(out)
    }

    /// The friction cones back as [`FrictionCone`]s.
    pub fn cones(&self) -> Vec<FrictionCone> {
        self.points
            .iter()
            .zip(&self.frames)
            .zip(&self.mu)
            .map(|((p, f), &mu)| FrictionCone {
                point: Vector3::from(*p),
                rotation: nalgebra::Matrix3::from_fn(|i, j| f[j][i]),
                mu,
            })
            .collect()
    }

    /// Number of rays.
    pub fn len(&self) -> usize {
        self.rays.len()
    }

    /// Whether there is no ray.
    pub fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }
}

/// The wrench `(f, p x f)` of a force `f` applied at `p`.
pub fn wrench(p: &Vector3<f64>, f: &Vector3<f64>) -> Vector6<f64> {
    let t = p.cross(f);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}
