//! The robotics front-end of stride, built on [`ocp`].
#![warn(missing_docs)]

pub mod occupancy;
pub mod plot;
