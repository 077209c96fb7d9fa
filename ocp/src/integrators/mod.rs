//! Numerical integration of the dynamics over one shooting interval.
pub mod rk4;
pub use rk4::{Rk4Scratch, integrate_interval, simulate};
