//! The robotics front-end of stride, built on [`ocp`].
#![warn(missing_docs)]

pub mod centroidal;
pub mod collision;
pub mod contact;
pub mod cwc;
pub mod gait;
pub mod json;
pub mod kinematics;
pub mod legs;
pub mod locomotion;
pub mod model;
pub mod occupancy;
pub mod plot;
pub mod sampling;
pub mod wholebody;

#[cfg(test)]
mod test_alloc;
