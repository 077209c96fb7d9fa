//! Tests of the `ocp` crate.
mod api;
mod degenerate;
mod derivatives;
mod examples;
mod models;
mod sqp;
mod suite;
mod transcription;
