//! Automatic framing: the camera and light a bare OBJ (or a scene file without a camera) gets.

use std::path::Path;

use glam::Vec3;

use super::obj::ObjMesh;
use super::{Camera, ImageSettings, PointLight, Scene, TreeSettings};
use crate::{Error, Result};

/// Vertical field of view of a framing camera, in degrees.
pub const FRAMING_FOV_Y: f32 = 45.0;

/// A camera that sees the whole box `lo..hi` and a point light that lights it.
///
/// The camera looks at the box centre from the front right and above (35 degrees round from +z towards +x,
/// 25 degrees up, +y being up as in most OBJ files), far enough back that the box's bounding sphere, with a 5%
/// margin, fits both the vertical and the horizontal field of view at `aspect` (width / height). The light sits
/// behind the camera and above it, with an intensity that gives the box centre an irradiance of pi, so a white
/// diffuse surface facing it has radiance about 1.
///
/// For boxes beyond about 1e18 units the light's intensity (and beyond about 1e37 the camera) overflows to
/// infinity; the loaders check and report that.
pub fn frame_bounds(lo: Vec3, hi: Vec3, aspect: f32) -> (Camera, PointLight) {
    let center = (lo + hi) / 2.0;
    // A flat or point-like box still needs a distance to stand back.
    let radius = ((hi - lo).length() / 2.0).max(1e-3 * center.length()).max(1e-6);
    let half_y = (FRAMING_FOV_Y / 2.0).to_radians();
    let half_x = (half_y.tan() * aspect.max(1e-3)).atan();
    let distance = 1.05 * radius / half_y.min(half_x).sin();
    let (azimuth, elevation) = (35f32.to_radians(), 25f32.to_radians());
    let dir = Vec3::new(azimuth.sin() * elevation.cos(), elevation.sin(), azimuth.cos() * elevation.cos());
    let eye = center + dir * distance;
    let camera =
        Camera { eye, look_at: center, up: Vec3::Y, fov_y: FRAMING_FOV_Y, aperture: 0.0, focus_distance: distance };
    let position = eye + dir * radius + Vec3::Y * (2.0 * radius);
    let intensity = Vec3::splat(std::f32::consts::PI * (position - center).length_squared());
    (camera, PointLight { position, intensity })
}

/// [`frame_bounds`], or an error naming `path` when the box is so large that the camera or light overflows.
pub(crate) fn checked_frame(lo: Vec3, hi: Vec3, aspect: f32, path: &Path) -> Result<(Camera, PointLight)> {
    let (camera, light) = frame_bounds(lo, hi, aspect);
    let finite = camera.eye.is_finite() && light.position.is_finite() && light.intensity.is_finite();
    if !finite || camera.focus_distance <= 0.0 {
        return Err(Error::invalid(path, format!("cannot frame the bounding box {lo} .. {hi}: it is too large")));
    }
    Ok((camera, light))
}

/// The scene for a bare OBJ: its materials, a framing camera and light, 640x480 at 1 spp (16 when its `Ke` faces
/// are area lights), default tree limits and a black background.
pub(crate) fn scene_around(mesh: ObjMesh, path: &Path) -> Result<Scene> {
    let image = ImageSettings::default();
    let (lo, hi) = mesh.geometry.bounds().ok_or_else(|| Error::invalid(path, "the mesh has no triangles"))?;
    let (camera, light) = checked_frame(lo, hi, image.aspect(), path)?;
    let mut scene = Scene {
        geometry: mesh.geometry,
        materials: mesh.materials,
        lights: vec![light.into()],
        camera,
        image,
        tree: TreeSettings::default(),
        background: Vec3::ZERO,
        warnings: mesh.warnings,
        frame: None,
        camera_motion: None,
        shutter_geometry: None,
    };
    scene.add_emitters_of_file(path);
    // As for a scene file without `spp`: Ke faces (soft shadows) are sampled, and one sample would leave them noise.
    if crate::plan::Effects::of(&scene).samples_anything() {
        scene.image.spp = super::file::DEFAULT_DISTRIBUTION_SPP;
    }
    Ok(scene)
}
