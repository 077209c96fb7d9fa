//! SVG figures, written as text to a caller-provided writer (the library never touches files).

pub mod cones;
pub mod contour;
pub mod densities;
pub mod gait;

pub use cones::{SectionCurve, SectionSettings, lipm_section, write_section_svg};

/// Escapes text for SVG.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
