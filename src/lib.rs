//! stride: optimal control with a robotics front-end.
pub use ocp;
pub use robotics;
pub mod view;
