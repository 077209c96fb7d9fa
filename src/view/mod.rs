//! The motion page: one self-contained HTML file that shows a locomotion result in 3-D (three.js),
//! offline from `file://`.
//!
//! [`Scene`] gathers what the page draws from the results (the plan, the contacts, and the robot
//! with its frames when there is a whole-body motion); [`write_page`] embeds it as JSON, with the
//! viewer's script (`viewer/src/viewer.js`) and the vendored three.js modules (`viewer/vendor/`), into
//! the page template (`viewer/src/page.html`). The modules are given to the page's import map as
//! `data:` URLs, so the page loads nothing from anywhere.
mod page;
mod scene;

pub use page::{PAGE_NAME, write_page};
pub use scene::{
    MeshData, PhaseView, PlanSeries, RobotMotion, RobotView, SCENE_FORMAT, Scene, SceneSettings,
    Shape, Surface, Swing,
};
