//! The default scene, embedded in the binary so that `raystream render` works with no files at all.

use std::path::Path;

use super::Scene;

/// The text of `scenes/whitted.toml`, the default scene.
pub const DEFAULT_SCENE_TOML: &str = include_str!("../../scenes/whitted.toml");

/// The default scene: a Whitted-1980-style checkerboard with a glass and a mirror sphere, 640x480.
///
/// It refers to no files. Errors in it would name `scenes/whitted.toml`; a test makes sure there are none.
pub fn default_scene() -> Scene {
    match Scene::from_toml_str(DEFAULT_SCENE_TOML, Path::new("scenes/whitted.toml")) {
        Ok(scene) => scene,
        // Unreachable for the shipped text (tests/scene_loading.rs parses it); a panic here is a build defect.
        Err(err) => panic!("the embedded default scene does not parse: {err}"),
    }
}
