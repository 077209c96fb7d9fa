//! The robotics front-end of stride, built on [`ocp`].
