//! Integration tests, one module per area.
#![allow(clippy::needless_range_loop)]
mod batch;
mod cli;
mod command;
mod contact;
mod cwc;
mod fuzz;
mod gait;
mod locomotion;
mod model;
mod mpc;
mod occupancy;
mod ocp;
mod robustness;
mod shared;
mod view;
mod wholebody;
