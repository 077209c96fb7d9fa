//! The robotics front-end of stride, built on [`ocp`].
#![warn(missing_docs)]

pub mod contact;
pub mod cwc;
pub mod plot;
