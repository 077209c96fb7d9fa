//! Tests of the `ocp` crate.
mod derivatives;
mod examples;
mod models;
mod sqp;
mod transcription;
