//! The robotics front-end of stride, built on [`ocp`].
#![warn(missing_docs)]
pub mod collision;
pub mod kinematics;
pub mod model;
pub mod sampling;
