//! The data of `../shared` (robot files, gait recordings) and how a test without it skips.
//!
//! A fresh clone has no `../shared`, so the tests that read it skip there. A skip must not hide in CI,
//! where the folder is expected: `.ci/run` sets `STRIDE_REQUIRE_SHARED=1`, and then a missing file
//! fails the test that wanted it instead of skipping it (the skip reason is printed on stderr either
//! way, which libtest shows only for failing tests or with `--nocapture`).

use std::path::PathBuf;

/// The environment variable that turns a skip for missing `../shared` data into a failure.
pub const REQUIRE: &str = "STRIDE_REQUIRE_SHARED";

/// Whether this run expects `../shared` ([`REQUIRE`] set, and not to `0`).
pub fn required() -> bool {
    std::env::var_os(REQUIRE).is_some_and(|v| !v.is_empty() && v != "0")
}

/// `../shared/<rel>` if `<rel>/<probe>` exists there; otherwise `None` after printing why the caller
/// skips, or a panic when [`REQUIRE`] is set.
pub fn shared_dir(rel: &str, probe: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(rel);
    if dir.join(probe).is_file() {
        return Some(dir);
    }
    let missing = dir.join(probe);
    if required() {
        panic!(
            "{} is absent, but {REQUIRE} is set: this run expects ../shared",
            missing.display()
        );
    }
    eprintln!("skipped: {} is absent", missing.display());
    None
}

/// The TALOS files every robot test reads, checked once so that CI fails in one named place too.
#[test]
fn shared_data_is_present_when_required() {
    let talos = shared_dir(
        "robots",
        "example-robot-data/robots/talos_data/robots/talos_reduced.urdf",
    );
    assert!(talos.is_some() || !required());
}
