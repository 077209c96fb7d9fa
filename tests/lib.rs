//! Integration tests, one module per area.
#![allow(clippy::needless_range_loop)]
mod ocp;
