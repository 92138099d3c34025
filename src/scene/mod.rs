//! What is rendered: geometry, materials, lights, camera and the settings that bound the ray tree.
//!
//! A [`Scene`] is plain data. It comes from a TOML scene file, a bare Wavefront OBJ, the embedded default scene,
//! or a program that fills it in itself; the loaders live in the submodules and all end in the same type.

use glam::Vec3;

pub use crate::rng::SamplerKind;

/// Materials, the closed set the shade stage dispatches on once per batch.
#[derive(Clone, Debug, PartialEq)]
pub enum Material {
    /// Whitted's model: Lambertian diffuse plus a normalised Phong highlight towards the lights, with an optional
    /// perfect-mirror term.
    Phong(Phong),
    /// Diffuse plus a normalised Phong lobe whose reflection is traced with glossy rays (distribution ray tracing).
    Glossy(Glossy),
    /// A perfect mirror.
    Mirror(Mirror),
    /// A dielectric interface (glass, water) with exact unpolarised Fresnel, smooth or rough.
    Dielectric(Dielectric),
}

/// Parameters of [`Material::Phong`].
#[derive(Clone, Debug, PartialEq)]
pub struct Phong {
    /// Diffuse albedo (MTL `Kd`). The BRDF's diffuse part is `kd / pi`.
    pub kd: Vec3,
    /// Specular colour of the highlight (MTL `Ks`).
    pub ks: Vec3,
    /// Phong exponent of the highlight (MTL `Ns`).
    pub ns: f32,
    /// Weight of a perfect-mirror reflection ray (MTL `illum 3` takes `Ks`). Zero spawns no reflection ray.
    pub kr: Vec3,
    /// Emitted radiance (MTL `Ke`), from the front of the triangles only. A scene loaded from a file makes every
    /// emissive material an area light ([`Light::Area`], [`Scene::add_emitters`]); without one naming it, the
    /// emission is only seen by the rays that hit it.
    pub emission: Vec3,
}

/// Parameters of [`Material::Glossy`]: `f = kd / pi + ks (ns + 2) / (2 pi) cos^ns(alpha)`, `alpha` the angle between
/// the outgoing direction and the mirror direction of the incoming one (the normalised modified Phong BRDF of
/// Lafortune & Willems 1994).
///
/// The lobe is both sampled by glossy reflection rays and evaluated towards sampled lights, the two combined by
/// multiple importance sampling; the diffuse part gets direct light only.
#[derive(Clone, Debug, PartialEq)]
pub struct Glossy {
    /// Diffuse albedo.
    pub kd: Vec3,
    /// Albedo of the lobe at normal incidence.
    pub ks: Vec3,
    /// Phong exponent of the lobe, at least 0: 256 in the paper's conference room.
    pub ns: f32,
    /// Emitted radiance, as for [`Phong::emission`].
    pub emission: Vec3,
}

/// Parameters of [`Material::Mirror`].
#[derive(Clone, Debug, PartialEq)]
pub struct Mirror {
    /// Reflectance of the mirror, per channel.
    pub kr: Vec3,
}

/// Parameters of [`Material::Dielectric`].
#[derive(Clone, Debug, PartialEq)]
pub struct Dielectric {
    /// Index of refraction of the inside (MTL `Ni`).
    pub ior: f32,
    /// Colour multiplied into both the reflected and the transmitted ray (MTL `Kd`/`Tf`; white for clear glass).
    pub tint: Vec3,
    /// Beckmann-equivalent roughness `alpha` in `[0, 1]`: 0 is a smooth interface (one reflected and one refracted
    /// ray); above 0, Walter et al. 2007's rough dielectric with the Phong microfacet distribution of exponent
    /// [`Dielectric::microfacet_exponent`] (frosted glass, glossy transmission).
    pub roughness: f32,
}

impl Dielectric {
    /// A smooth dielectric of index `ior` and tint `tint`.
    pub fn smooth(ior: f32, tint: Vec3) -> Dielectric {
        Dielectric { ior, tint, roughness: 0.0 }
    }

    /// The Phong microfacet exponent `2 / alpha^2 - 2` of the roughness (infinite when smooth).
    pub fn microfacet_exponent(&self) -> f32 {
        2.0 / (self.roughness * self.roughness) - 2.0
    }

    /// True when the interface is rough (glossy transmission).
    pub fn is_rough(&self) -> bool {
        self.roughness > 0.0
    }
}

impl Material {
    /// A grey diffuse material: what faces without a material get.
    pub fn default_diffuse() -> Self {
        Material::Phong(Phong { kd: Vec3::splat(0.7), ks: Vec3::ZERO, ns: 1.0, kr: Vec3::ZERO, emission: Vec3::ZERO })
    }

    /// The radiance the material emits (zero for mirrors and dielectrics, which cannot emit).
    pub fn emission(&self) -> Vec3 {
        match self {
            Material::Phong(p) => p.emission,
            Material::Glossy(g) => g.emission,
            Material::Mirror(_) | Material::Dielectric(_) => Vec3::ZERO,
        }
    }

    /// A black surface emitting `radiance`: the material of an area light's own geometry.
    pub fn emitter(radiance: Vec3) -> Self {
        Material::Phong(Phong { kd: Vec3::ZERO, ks: Vec3::ZERO, ns: 1.0, kr: Vec3::ZERO, emission: radiance })
    }
}

/// A named material, as the scene declares it.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedMaterial {
    /// The name from the TOML table or the MTL `newmtl` line.
    pub name: String,
    /// The material.
    pub material: Material,
}

/// An isotropic point light: radiant intensity `intensity` (per channel, W/sr), so the irradiance at distance `r`
/// facing the light is `intensity / r^2`.
#[derive(Clone, Debug, PartialEq)]
pub struct PointLight {
    /// Position in world space.
    pub position: Vec3,
    /// Radiant intensity per channel.
    pub intensity: Vec3,
}

/// An area light: every triangle whose material is `material`, emitting that material's
/// [`Material::emission`] from its front side. Shadow rays go to points sampled uniformly by area over the
/// triangles; rays that hit them see the emission.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AreaLight {
    /// Index into [`Scene::materials`] of the emissive material.
    pub material: u32,
}

/// The lights of a scene, the closed set the shade and spawn stages dispatch on once per light.
#[derive(Clone, Debug, PartialEq)]
pub enum Light {
    /// A point light: one shadow ray per lit hit, never seen by rays.
    Point(PointLight),
    /// Emissive triangles: [`TreeSettings::light_samples`] shadow rays per lit hit (soft shadows), seen by rays.
    Area(AreaLight),
}

impl Light {
    /// The point light, if this is one.
    pub fn as_point(&self) -> Option<&PointLight> {
        match self {
            Light::Point(p) => Some(p),
            Light::Area(_) => None,
        }
    }
}

impl From<PointLight> for Light {
    fn from(p: PointLight) -> Light {
        Light::Point(p)
    }
}

impl From<AreaLight> for Light {
    fn from(a: AreaLight) -> Light {
        Light::Area(a)
    }
}

/// A pinhole camera, or a thin lens when `aperture > 0` (depth of field).
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: Vec3,
    /// The point the camera looks at.
    pub look_at: Vec3,
    /// Up direction; need not be orthogonal to the view direction.
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y: f32,
    /// Diameter of the thin lens, in scene units; 0 is a pinhole.
    pub aperture: f32,
    /// Distance from the eye to the plane in focus, along the view direction.
    pub focus_distance: f32,
}

/// Image size and sampling.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageSettings {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Samples per pixel. One sample goes through the pixel centre; more are jittered, keyed by pixel and sample.
    pub spp: u32,
    /// The sampler that draws every random number of the render (`sampler = "sobol"` in `[image]`).
    pub sampler: SamplerKind,
}

/// The shape of the ray tree: how deep it goes, where it is pruned, and how much it branches.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeSettings {
    /// The deepest bounce traced: camera rays are depth 0, and nothing is spawned from depth `max_depth`.
    pub max_depth: u32,
    /// Ray-tree attenuation cutoff: a secondary ray whose largest throughput channel is below this is not spawned.
    pub cutoff: f32,
    /// Shadow rays per area light at every hit it lights (point lights always get one). At least 1.
    pub light_samples: u32,
    /// Child rays per hit on a glossy material or a rough dielectric (mirrors and smooth glass always get one of
    /// each kind). At least 1.
    pub glossy_samples: u32,
}

impl Default for TreeSettings {
    fn default() -> Self {
        TreeSettings { max_depth: DEFAULT_MAX_DEPTH, cutoff: DEFAULT_CUTOFF, light_samples: 1, glossy_samples: 1 }
    }
}

/// Default `max_depth`, as in Boulos et al. 2007.
pub const DEFAULT_MAX_DEPTH: u32 = 50;
/// Default ray-tree attenuation cutoff (Rayshade used 0.002; Hall & Greenberg 1983 introduced the idea).
pub const DEFAULT_CUTOFF: f32 = 1e-3;

/// Triangle geometry, flattened: every mesh of the scene, transformed to world space, in declaration order.
///
/// Triangle `i` has corners `positions[indices[i][k]]` and material `materials[material_of[i]]`. For a scene made
/// from one OBJ, `i` counts triangles in OBJ face order after fan triangulation, the numbering that
/// `../shared/anchors/embree-rays` uses.
///
/// A triangle may carry *shading normals*, one per corner (OBJ `vn`, or the exact normals of a built-in curved
/// shape), which shading interpolates across it; traversal never sees them. Triangles without them are shaded
/// with their geometric normal. The rules that keep rays on the right side of the surface when the two normals
/// disagree are in `docs/scene-format.md` ("Shading normals").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Geometry {
    /// Vertex positions in world space.
    pub positions: Vec<Vec3>,
    /// Three vertex indices per triangle.
    pub indices: Vec<[u32; 3]>,
    /// Material index per triangle, into [`Scene::materials`].
    pub material_of: Vec<u32>,
    /// Shading normals in world space (unit length), which [`Geometry::normal_indices`] refers to.
    pub normals: Vec<Vec3>,
    /// Per triangle, the indices into [`Geometry::normals`] of its three corners' shading normals, or
    /// [`Geometry::FLAT`] for a triangle shaded with its geometric normal. It may be shorter than
    /// [`Geometry::indices`] (empty when no triangle has shading normals): triangles past its end are flat, so code
    /// that appends plain triangles stays correct. An index out of range, or a corner normal that is zero or not
    /// finite, also makes the triangle flat.
    pub normal_indices: Vec<[u32; 3]>,
}

impl Geometry {
    /// The [`Geometry::normal_indices`] entry of a triangle without shading normals.
    pub const FLAT: [u32; 3] = [u32::MAX; 3];

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// The three corners of triangle `i`.
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// All triangles as corner triples, the form the BVH builder takes.
    pub fn triangles(&self) -> Vec<[Vec3; 3]> {
        (0..self.len()).map(|i| self.triangle(i)).collect()
    }

    /// The unit shading normals of triangle `i`'s corners, or `None` when it is shaded flat (see
    /// [`Geometry::normal_indices`]).
    pub fn shading_normals(&self, i: usize) -> Option<[Vec3; 3]> {
        let corners = self.normal_indices.get(i)?;
        let mut out = [Vec3::ZERO; 3];
        for (slot, &k) in out.iter_mut().zip(corners) {
            let n = self.normals.get(k as usize)?.normalize_or_zero();
            if n == Vec3::ZERO {
                return None;
            }
            *slot = n;
        }
        Some(out)
    }

    /// True when some triangle has shading normals.
    pub fn has_shading_normals(&self) -> bool {
        (0..self.normal_indices.len().min(self.len())).any(|i| self.shading_normals(i).is_some())
    }

    /// Drops every shading normal, so that all triangles are shaded flat (TOML `smooth = false`).
    pub fn flatten(&mut self) {
        self.normals.clear();
        self.normal_indices.clear();
    }

    /// Appends `other`'s triangles, with their shading normals, mapping each triangle's material through
    /// `material` (from `other`'s index to this geometry's).
    pub fn append(&mut self, other: &Geometry, mut material: impl FnMut(u32) -> u32) {
        let (base, normal_base) = (self.positions.len() as u32, self.normals.len() as u32);
        if other.normal_indices.iter().any(|&k| k != Self::FLAT) {
            self.normal_indices.resize(self.len(), Self::FLAT);
            let shifted = |k: [u32; 3]| if k == Self::FLAT { k } else { k.map(|v| v.saturating_add(normal_base)) };
            self.normal_indices.extend(other.normal_indices.iter().map(|&k| shifted(k)));
            self.normal_indices.resize(self.len() + other.len(), Self::FLAT);
            self.normals.extend(&other.normals);
        }
        self.positions.extend(&other.positions);
        self.indices.extend(other.indices.iter().map(|t| t.map(|v| v + base)));
        self.material_of.extend(other.material_of.iter().map(|&m| material(m)));
    }

    /// Axis-aligned bounds of all vertices referenced by triangles, or `None` when empty.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for tri in &self.indices {
            for &v in tri {
                let p = self.positions[v as usize];
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        (!self.is_empty()).then_some((lo, hi))
    }
}

/// A complete scene, ready to render.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// All triangles.
    pub geometry: Geometry,
    /// Materials, indexed by [`Geometry::material_of`].
    pub materials: Vec<NamedMaterial>,
    /// Point and area lights. Loaders add an [`Light::Area`] for every emissive material ([`Scene::add_emitters`]).
    pub lights: Vec<Light>,
    /// The camera.
    pub camera: Camera,
    /// Image size and samples per pixel.
    pub image: ImageSettings,
    /// Ray-tree limits.
    pub tree: TreeSettings,
    /// Radiance of rays that leave the scene.
    pub background: Vec3,
    /// Non-fatal findings of the loader (a missing MTL, dropped faces), one line each, for the CLI to print.
    pub warnings: Vec<String>,
    /// The frame of an animation the scene is posed at, which keys the sampler
    /// ([`crate::rng::PathKey::frame_root`]) so that noise differs from frame to frame; `None` for a still, which
    /// renders exactly as a scene without motion always has.
    pub frame: Option<u32>,
    /// The camera over the frame's shutter when it is keyed ([`motion::CameraMotion`]): with the shutter open and
    /// the camera moving, each camera ray is traced from the camera at its own time (camera motion blur).
    /// [`Scene::camera`] is the camera at the frame's time.
    pub camera_motion: Option<motion::CameraMotion>,
    /// The geometry over the frame's shutter when some of it moves while the shutter is open
    /// ([`motion::ShutterGeometry`]): each ray meets the moving triangles at its own time (object motion blur).
    /// [`Scene::geometry`] is the geometry at the frame's time.
    pub shutter_geometry: Option<motion::ShutterGeometry>,
}

mod builtin;
pub mod file;
mod frame;
mod lines;
pub mod motion;
mod mtl;
pub mod obj;
pub mod shapes;

pub use builtin::{default_scene, DEFAULT_SCENE_TOML};
pub use frame::frame_bounds;
pub use mtl::MtlReflection;

use std::path::Path;

use crate::{Error, Result};

/// Largest image width or height accepted, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// Largest `width * height * spp` accepted (2^28 samples, a 16384x16384 image at one sample per pixel).
pub const MAX_SAMPLES: u64 = 1 << 28;
/// Largest samples per pixel accepted.
pub const MAX_SPP: u32 = 65536;
/// Largest `max_depth` accepted.
pub const MAX_DEPTH_LIMIT: u32 = 1000;
/// Largest `light_samples` or `glossy_samples` accepted.
pub const MAX_BRANCHING: u32 = 256;
/// Largest Phong exponent (`ns`, MTL `Ns`) accepted. A lobe of exponent 10^6 is a mirror to within a milliradian;
/// much beyond 10^8, `cos^ns` of a cosine that rounds a hair above 1 overflows and the lobe's light is lost.
pub const MAX_PHONG_EXPONENT: f32 = 1e6;

impl Default for ImageSettings {
    /// 640x480 at one sample per pixel, the default sampler.
    fn default() -> Self {
        ImageSettings { width: 640, height: 480, spp: 1, sampler: SamplerKind::default() }
    }
}

impl ImageSettings {
    /// Checks the limits ([`MAX_IMAGE_SIDE`], [`MAX_SPP`], [`MAX_SAMPLES`]); the error says what is wrong, for the
    /// caller to wrap with the file or option it came from.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let side = 1..=MAX_IMAGE_SIDE;
        if !side.contains(&self.width) || !side.contains(&self.height) {
            return Err(format!(
                "image size {}x{} is out of range: width and height must be 1..={MAX_IMAGE_SIDE}",
                self.width, self.height
            ));
        }
        if !(1..=MAX_SPP).contains(&self.spp) {
            return Err(format!("spp {} is out of range: it must be 1..={MAX_SPP}", self.spp));
        }
        let samples = u64::from(self.width) * u64::from(self.height) * u64::from(self.spp);
        if samples > MAX_SAMPLES {
            return Err(format!(
                "{}x{} pixels at {} spp is {samples} samples, more than the limit of {MAX_SAMPLES}",
                self.width, self.height, self.spp
            ));
        }
        Ok(())
    }

    /// Width divided by height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height.max(1) as f32
    }
}

impl TreeSettings {
    /// Checks `max_depth <= MAX_DEPTH_LIMIT`, `cutoff` in `[0, 1]` and the branching factors in
    /// `1..=MAX_BRANCHING`; the error says what is wrong.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.max_depth > MAX_DEPTH_LIMIT {
            return Err(format!("max_depth {} is more than the limit of {MAX_DEPTH_LIMIT}", self.max_depth));
        }
        if !(0.0..=1.0).contains(&self.cutoff) {
            return Err(format!("cutoff {} is out of range: it must be in [0, 1]", self.cutoff));
        }
        for (name, n) in [("light_samples", self.light_samples), ("glossy_samples", self.glossy_samples)] {
            if !(1..=MAX_BRANCHING).contains(&n) {
                return Err(format!("{name} {n} is out of range: it must be 1..={MAX_BRANCHING}"));
            }
        }
        Ok(())
    }
}

impl Scene {
    /// The shutter `(open, close)` of the frame when something moves while it is open (the geometry, or the
    /// camera): the interval camera rays draw their times from.
    pub fn shutter_interval(&self) -> Option<(f32, f32)> {
        if let Some(g) = &self.shutter_geometry {
            return Some((g.times.open, g.times.close));
        }
        self.camera_motion.as_ref().filter(|m| m.blurs()).map(|m| (m.open, m.close))
    }

    /// Moves the scene's vertices to `positions` (world space, one per [`Geometry::positions`] entry, in the same
    /// order): a deformation that keeps the triangles, their materials and shading normals. Pass the scene to
    /// [`Renderer::update`](crate::render::Renderer::update) to refit the renderer's BVH to it.
    ///
    /// # Errors
    /// [`Error::Setting`](crate::Error::Setting) when `positions` has another length than the scene's vertex
    /// list, or a position that is not finite (named by its index). The scene is then unchanged.
    pub fn set_positions(&mut self, positions: &[Vec3]) -> Result<()> {
        let (had, given) = (self.geometry.positions.len(), positions.len());
        if had != given {
            return Err(Error::Setting(format!("{given} vertex positions given for a scene of {had} vertices")));
        }
        if let Some((i, p)) = positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(Error::Setting(format!("vertex {i}: position {p} is not finite")));
        }
        self.geometry.positions.copy_from_slice(positions);
        Ok(())
    }

    /// Adds an [`Light::Area`] for every material with non-zero emission that some triangle uses and no light names
    /// yet, in material order. The loaders call it, so emissive MTL (`Ke`) and TOML (`emission`) materials light the
    /// scene; a scene built in code calls it to get the same.
    pub fn add_emitters(&mut self) {
        let mut used = vec![false; self.materials.len()];
        for &m in &self.geometry.material_of {
            if let Some(u) = used.get_mut(m as usize) {
                *u = true;
            }
        }
        for (m, material) in self.materials.iter().enumerate() {
            let named = self.lights.iter().any(|l| matches!(l, Light::Area(a) if a.material as usize == m));
            if used[m] && !named && material.material.emission() != Vec3::ZERO {
                self.lights.push(Light::Area(AreaLight { material: m as u32 }));
            }
        }
    }

    /// [`Scene::add_emitters`] for a loader of `file`: an emissive material whose triangles all lack area (degenerate
    /// faces, which no ray can hit) would light nothing and could not be sampled, so it is not made a light, and a
    /// warning naming `file` says so.
    pub(crate) fn add_emitters_of_file(&mut self, file: &Path) {
        let before = self.lights.len();
        self.add_emitters();
        if self.lights.len() == before {
            return;
        }
        let mut area = vec![0.0f64; self.materials.len()];
        for t in 0..self.geometry.len() {
            if let Some(sum) = area.get_mut(self.geometry.material_of[t] as usize) {
                *sum += crate::light::triangle_area(&self.geometry.triangle(t));
            }
        }
        for light in self.lights.split_off(before) {
            match &light {
                Light::Area(a) if !crate::light::is_usable_area(area[a.material as usize]) => {
                    self.warnings.push(format!(
                        "{}: material `{}` emits light but its triangles have no area: it is not a light",
                        file.display(),
                        self.materials[a.material as usize].name
                    ));
                }
                _ => self.lights.push(light),
            }
        }
    }

    /// Parses a TOML scene file's text. `scene_path` names the file in errors, and its directory is the base of
    /// relative mesh paths (see `docs/scene-format.md`); the file itself is not read.
    pub fn from_toml_str(text: &str, scene_path: &Path) -> Result<Scene> {
        file::parse_scene(text, scene_path)
    }

    /// Loads a bare OBJ (with its MTL) and frames it: camera, one point light and default settings, as
    /// `docs/scene-format.md` describes.
    pub fn from_obj(path: &Path) -> Result<Scene> {
        let mesh = obj::load_obj(path)?;
        frame::scene_around(mesh, path)
    }
}

/// Loads a scene and its [`motion::Animation`] (empty for a bare OBJ or a scene without motion): the scene is
/// posed as a still at the first frame of `[animation] frames` (frame 0 without it), and the animation poses it
/// at any other frame ([`motion::Animation::pose`]).
pub fn load_animated(path: &Path) -> Result<(Scene, motion::Animation)> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if ext.as_deref() == Some("toml") {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        return file::parse_animated(&text, path);
    }
    Ok((load_scene(path)?, motion::Animation::default()))
}

/// Loads a scene from a file, by extension: `.toml` is a scene file, `.obj` a bare OBJ framed automatically
/// (case-insensitive). Anything else is an error naming the file.
pub fn load_scene(path: &Path) -> Result<Scene> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("toml") => {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
            Scene::from_toml_str(&text, path)
        }
        Some("obj") => Scene::from_obj(path),
        _ => Err(Error::invalid(path, "unknown scene format: expected a .toml scene file or a .obj mesh")),
    }
}
