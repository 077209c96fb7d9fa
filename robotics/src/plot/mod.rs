//! SVG figures.
pub mod densities;
