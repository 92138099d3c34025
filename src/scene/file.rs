//! TOML scene files; `docs/scene-format.md` is the reference for every key.
//!
//! The file is deserialised into the `*Spec` structs (unknown keys are errors), then checked and built into a
//! [`Scene`]. Values that a check may reject are kept [`Spanned`] so that every error names its line; toml itself
//! attaches spans to type errors and to errors raised by the number types below.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::ops::Range;
use std::path::{Component, Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;
use toml::Spanned;

use super::motion::{
    frame_path, Animation, CameraKey, CameraMotion, CameraPath, EntryMotion, KeyedTransform, MeshSequence, Placement,
    Shutter, TransformKey,
};
use super::mtl::{make_glossy, MtlReflection};
use super::obj::{load_obj, DEFAULT_MATERIAL_NAME};
use super::shapes::{self, MAX_CHECKER_TILES, MAX_SPHERE_LEVEL};
use super::{
    frame, lines, AreaLight, Camera, Dielectric, Geometry, Glossy, ImageSettings, Light, Material, Mirror,
    NamedMaterial, Phong, PointLight, Scene, TreeSettings, MAX_BRANCHING, MAX_DEPTH_LIMIT, MAX_IMAGE_SIDE,
    MAX_PHONG_EXPONENT, MAX_SAMPLES, MAX_SPP,
};
use crate::{Error, Result};

/// Vertical field of view when `[camera]` gives none, in degrees.
pub const DEFAULT_FOV_Y: f32 = 45.0;
/// Most segments the shutter may be cut into for moving geometry (`[animation] motion_segments`).
pub const MAX_MOTION_SEGMENTS: u32 = 16;
/// Furthest a shutter may open or close from its frame's time, in frames.
pub const MAX_SHUTTER: f32 = 1.0;
/// Icosphere subdivision level of a `[[sphere]]` without `subdivisions` (20,480 triangles).
pub const DEFAULT_SPHERE_LEVEL: u32 = 5;
/// Checkerboard tiles per side without `tiles`.
pub const DEFAULT_CHECKER_TILES: u32 = 8;
/// Icosphere subdivision level of a sphere light without `subdivisions` (1,280 triangles).
pub const DEFAULT_SPHERE_LIGHT_LEVEL: u32 = 3;
/// Samples per pixel of a scene file without `spp` that samples something (depth of field, area lights, glossy
/// or rough materials); one that samples nothing gets 1.
pub const DEFAULT_DISTRIBUTION_SPP: u32 = 16;

/// Parses and builds a scene file's text; see [`Scene::from_toml_str`].
pub(crate) fn parse_scene(text: &str, path: &Path) -> Result<Scene> {
    parse_animated(text, path).map(|(scene, _)| scene)
}

/// Parses and builds a scene file's text with its animation; see [`super::load_animated`].
pub(crate) fn parse_animated(text: &str, path: &Path) -> Result<(Scene, Animation)> {
    let spec: SceneSpec = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
    Builder::new(path, text, &spec)?.build(&spec)
}

/// The pinhole camera of a key (no lens).
fn key_camera(k: &CameraKey) -> Camera {
    Camera { eye: k.eye, look_at: k.look_at, up: k.up, fov_y: k.fov_y, aperture: 0.0, focus_distance: 1.0 }
}

fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> Error {
    let message = e.message().trim().replace('\n', "; ");
    match e.span() {
        Some(span) => Error::at_line(path, lines::line_of_offset(text, span.start), message),
        None => Error::invalid(path, message),
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Value types: they reject non-finite and out-of-domain numbers while deserialising, so toml reports the line.

/// A finite number (TOML integers are accepted too).
#[derive(Clone, Copy, Debug)]
struct F(f32);

impl<'de> Deserialize<'de> for F {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let x = f64::deserialize(d)?;
        finite(x).map(F).map_err(de::Error::custom)
    }
}

fn finite(x: f64) -> std::result::Result<f32, String> {
    let y = x as f32;
    if y.is_finite() {
        Ok(y)
    } else {
        Err(format!("{x} is not a finite number"))
    }
}

/// A point or direction `[x, y, z]`.
#[derive(Clone, Copy, Debug)]
struct V3(Vec3);

impl<'de> Deserialize<'de> for V3 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let [x, y, z] = <[F; 3]>::deserialize(d)?;
        Ok(V3(Vec3::new(x.0, y.0, z.0)))
    }
}

/// A number `s` (meaning `[s, s, s]`) or `[x, y, z]`, all finite.
#[derive(Clone, Copy, Debug)]
struct Splat(Vec3);

struct SplatVisitor;

impl<'de> Visitor<'de> for SplatVisitor {
    type Value = Vec3;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number or an array of three numbers")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> std::result::Result<Vec3, E> {
        finite(v).map(Vec3::splat).map_err(E::custom)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> std::result::Result<Vec3, E> {
        self.visit_f64(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> std::result::Result<Vec3, E> {
        self.visit_f64(v as f64)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Vec3, A::Error> {
        let mut c = [0.0; 3];
        for (k, slot) in c.iter_mut().enumerate() {
            *slot = seq.next_element::<F>()?.ok_or_else(|| de::Error::invalid_length(k, &self))?.0;
        }
        if seq.next_element::<de::IgnoredAny>()?.is_some() {
            return Err(de::Error::invalid_length(4, &self));
        }
        Ok(Vec3::from_array(c))
    }
}

impl<'de> Deserialize<'de> for Splat {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(SplatVisitor).map(Splat)
    }
}

/// A colour or intensity: a number or `[r, g, b]`, non-negative.
#[derive(Clone, Copy, Debug)]
struct Rgb(Vec3);

impl<'de> Deserialize<'de> for Rgb {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = d.deserialize_any(SplatVisitor)?;
        if v.min_element() < 0.0 {
            return Err(de::Error::custom(format!("colour {v} has a negative component")));
        }
        Ok(Rgb(v))
    }
}

/// `x` for an error message: in scientific notation when very large or small, so that `1e30` does not print as
/// thirty-one digits.
fn short(x: f32) -> String {
    if x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

// ---------------------------------------------------------------------------------------------------------------
// The file's structure.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneSpec {
    root: Option<String>,
    background: Option<Rgb>,
    camera: Option<Spanned<CameraSpec>>,
    animation: Option<Spanned<AnimationSpec>>,
    image: Option<Spanned<ImageSpec>>,
    render: Option<RenderSpec>,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<MaterialSpec>>,
    #[serde(default)]
    light: Vec<Spanned<LightSpec>>,
    #[serde(default)]
    mesh: Vec<Spanned<MeshSpec>>,
    #[serde(default)]
    sphere: Vec<Spanned<SphereSpec>>,
    #[serde(default)]
    checkerboard: Vec<Spanned<CheckerSpec>>,
    #[serde(default, rename = "box")]
    boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default)]
    quad: Vec<Spanned<QuadSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    eye: Option<V3>,
    look_at: Option<V3>,
    up: Option<V3>,
    fov_y: Option<Spanned<F>>,
    aperture: Option<Spanned<F>>,
    focus_distance: Option<Spanned<F>>,
    #[serde(default)]
    key: Vec<Spanned<CameraKeySpec>>,
}

/// A `[[camera.key]]`: the camera at one time of its path.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraKeySpec {
    time: Spanned<F>,
    eye: V3,
    look_at: V3,
    up: Option<Spanned<V3>>,
    fov_y: Option<Spanned<F>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnimationSpec {
    frames: Option<Spanned<[u32; 2]>>,
    shutter: Option<Spanned<[F; 2]>>,
    motion_segments: Option<Spanned<u32>>,
}

/// A `[[mesh.key]]` (or any geometry entry's): its keyed transform at one time.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TransformKeySpec {
    time: Spanned<F>,
    translate: Option<V3>,
    scale: Option<Spanned<Splat>>,
    rotate: Option<V3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageSpec {
    width: Option<Spanned<u32>>,
    height: Option<Spanned<u32>>,
    spp: Option<Spanned<u32>>,
    sampler: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderSpec {
    max_depth: Option<Spanned<u32>>,
    cutoff: Option<Spanned<F>>,
    light_samples: Option<Spanned<u32>>,
    glossy_samples: Option<Spanned<u32>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialSpec {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    kd: Option<Rgb>,
    ks: Option<Rgb>,
    ns: Option<Spanned<F>>,
    kr: Option<Rgb>,
    emission: Option<Rgb>,
    ior: Option<Spanned<F>>,
    tint: Option<Rgb>,
    roughness: Option<Spanned<F>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightSpec {
    #[serde(rename = "type")]
    kind: Option<Spanned<String>>,
    position: Option<V3>,
    intensity: Option<Rgb>,
    origin: Option<V3>,
    u: Option<V3>,
    v: Option<V3>,
    corners: Option<[V3; 3]>,
    center: Option<V3>,
    radius: Option<Spanned<F>>,
    subdivisions: Option<Spanned<u32>>,
    radiance: Option<Rgb>,
    transform: Option<TransformSpec>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct TransformSpec {
    translate: Option<V3>,
    scale: Option<Spanned<Splat>>,
    rotate: Option<V3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshSpec {
    path: Spanned<String>,
    material: Option<Spanned<String>>,
    smooth: Option<bool>,
    reflection: Option<Spanned<String>>,
    transform: Option<TransformSpec>,
    frames: Option<Spanned<[u32; 2]>>,
    shutter_close: Option<Spanned<String>>,
    #[serde(default)]
    key: Vec<Spanned<TransformKeySpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SphereSpec {
    center: V3,
    radius: Spanned<F>,
    material: Option<Spanned<String>>,
    subdivisions: Option<Spanned<u32>>,
    smooth: Option<bool>,
    transform: Option<TransformSpec>,
    #[serde(default)]
    key: Vec<Spanned<TransformKeySpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckerSpec {
    center: V3,
    size: Spanned<F>,
    tiles: Option<Spanned<u32>>,
    materials: [Spanned<String>; 2],
    transform: Option<TransformSpec>,
    #[serde(default)]
    key: Vec<Spanned<TransformKeySpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxSpec {
    center: V3,
    size: Spanned<Splat>,
    material: Option<Spanned<String>>,
    transform: Option<TransformSpec>,
    #[serde(default)]
    key: Vec<Spanned<TransformKeySpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QuadSpec {
    origin: V3,
    u: V3,
    v: V3,
    material: Option<Spanned<String>>,
    transform: Option<TransformSpec>,
    #[serde(default)]
    key: Vec<Spanned<TransformKeySpec>>,
}

/// A geometry-making entry, for building them all in file order.
enum Item<'a> {
    Mesh(&'a MeshSpec),
    Sphere(&'a SphereSpec),
    Checker(&'a CheckerSpec),
    Box(&'a BoxSpec),
    Quad(&'a QuadSpec),
}

fn in_file_order(spec: &SceneSpec) -> Vec<(Range<usize>, Item<'_>)> {
    let mut items: Vec<(Range<usize>, Item)> = Vec::new();
    items.extend(spec.mesh.iter().map(|s| (s.span(), Item::Mesh(s.get_ref()))));
    items.extend(spec.sphere.iter().map(|s| (s.span(), Item::Sphere(s.get_ref()))));
    items.extend(spec.checkerboard.iter().map(|s| (s.span(), Item::Checker(s.get_ref()))));
    items.extend(spec.boxes.iter().map(|s| (s.span(), Item::Box(s.get_ref()))));
    items.extend(spec.quad.iter().map(|s| (s.span(), Item::Quad(s.get_ref()))));
    items.sort_by_key(|(span, _)| span.start);
    items
}

/// `path` made absolute for an error message, component by component: symbolic links and `..` are resolved as far
/// as the path exists, and the rest (the file may not exist) is taken as written, `..` lexically.
fn resolved(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for component in absolute.components() {
        match component {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
        if let Ok(real) = out.canonicalize() {
            out = real;
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------------------------
// Building.

struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
    /// What relative mesh paths are relative to: the scene file's directory joined with `root`.
    base: PathBuf,
    materials: Vec<NamedMaterial>,
    by_name: HashMap<&'a str, u32>,
    default_material: Option<u32>,
    geometry: Geometry,
    warnings: Vec<String>,
    /// First line of the geometry entry being built, for errors about the entry as a whole.
    entry_line: usize,
    /// The moving entries.
    entries: Vec<EntryMotion>,
    /// The frame the scene is posed at as a still: the first of `[animation] frames`, or 0.
    still: u32,
}

impl<'a> Builder<'a> {
    fn new(path: &'a Path, text: &'a str, spec: &'a SceneSpec) -> Result<Self> {
        let dir = path.parent().unwrap_or(Path::new(""));
        let base = dir.join(spec.root.as_deref().unwrap_or(""));
        let mut b = Builder {
            path,
            text,
            base,
            materials: Vec::new(),
            by_name: HashMap::new(),
            default_material: None,
            geometry: Geometry::default(),
            warnings: Vec::new(),
            entry_line: 1,
            entries: Vec::new(),
            still: 0,
        };
        let mut named: Vec<(&String, &Spanned<MaterialSpec>)> = spec.materials.iter().collect();
        named.sort_by_key(|(_, m)| m.span().start);
        for (name, m) in named {
            let material = b.material(m)?;
            b.by_name.insert(name, b.materials.len() as u32);
            b.materials.push(NamedMaterial { name: name.clone(), material });
        }
        Ok(b)
    }

    fn line(&self, span: Range<usize>) -> usize {
        lines::line_of_offset(self.text, span.start)
    }

    /// The line where `key` is set in the table starting at `span` (toml spans a table by its header only), for
    /// keys known only to be present; else the table's first line.
    fn key_line(&self, span: Range<usize>, key: &str) -> usize {
        let first = self.line(span.clone());
        let text = self.text.get(span.start..).unwrap_or_default();
        let is_key = |l: &str| l.trim_start().strip_prefix(key).is_some_and(|r| r.trim_start().starts_with('='));
        let body = text.lines().enumerate().take_while(|(k, l)| *k == 0 || !l.trim_start().starts_with('['));
        body.filter(|(_, l)| is_key(l)).map(|(k, _)| first + k).next().unwrap_or(first)
    }

    fn at<T>(&self, value: &Spanned<T>, message: impl Into<String>) -> Error {
        Error::at_line(self.path, self.line(value.span()), message)
    }

    fn build(mut self, spec: &SceneSpec) -> Result<(Scene, Animation)> {
        let (frames, shutter) = self.animation(spec.animation.as_ref())?;
        self.still = frames.map_or(0, |f| f.0);
        for (span, item) in in_file_order(spec) {
            self.entry_line = self.line(span.clone());
            match item {
                Item::Mesh(m) => self.mesh(m)?,
                Item::Sphere(s) => self.sphere(s)?,
                Item::Checker(c) => self.checker(c)?,
                Item::Box(b) => self.cuboid(b)?,
                Item::Quad(q) => self.quad(q)?,
            }
        }
        // Area lights are geometry too, added after every mesh and shape so that those keep their triangle numbers.
        let mut lights = Vec::with_capacity(spec.light.len());
        for (k, l) in spec.light.iter().enumerate() {
            self.entry_line = self.line(l.span());
            lights.push(self.light(k + 1, l)?);
        }
        let Some((lo, hi)) = self.geometry.bounds() else {
            return Err(Error::invalid(self.path, "the scene has no triangles: add a [[mesh]] or a shape"));
        };
        let (mut image, spp_given) = self.image(spec.image.as_ref())?;
        let tree = self.tree(spec.render.as_ref())?;
        let (camera, path) = match &spec.camera {
            Some(c) if !c.get_ref().key.is_empty() => {
                let (base, path) = self.camera_path(c)?;
                for k in path.keys() {
                    self.check_lens(c, &path.camera_at(k.time, &base), &image)?;
                }
                (path.camera_at(self.still as f32, &base), Some(path))
            }
            Some(c) => {
                let camera = self.camera(c)?;
                self.check_lens(c, &camera, &image)?;
                (camera, None)
            }
            None => (frame::checked_frame(lo, hi, image.aspect(), self.path)?.0, None),
        };
        for NamedMaterial { name, material } in &self.materials {
            if let Material::Glossy(g) = material {
                let sum = g.kd + g.ks;
                if sum.max_element() > 1.0 {
                    self.warnings.push(format!(
                        "{}: glossy material `{name}` has kd + ks = {sum} above 1 in some channel: it reflects more \
                         light than it receives",
                        self.path.display()
                    ));
                }
            }
        }
        let mut scene = Scene {
            geometry: self.geometry,
            materials: self.materials,
            lights,
            camera,
            image: image.clone(),
            tree,
            background: spec.background.map_or(Vec3::ZERO, |c| c.0),
            warnings: self.warnings,
            frame: None,
            camera_motion: path.as_ref().map(|path| CameraMotion {
                path: path.clone(),
                open: self.still as f32 + shutter.open,
                close: self.still as f32 + shutter.close,
            }),
            shutter_geometry: None,
        };
        let animation = Animation { camera: path, shutter, frames, entries: self.entries };
        // The still is posed at its frame: keyed entries move off their rest pose. Over an open shutter a mesh
        // sequence is blurred between the still's file and the next, read here.
        let deformations = if shutter.close > shutter.open {
            animation.load_sequences(self.still..self.still + 1)?
        } else {
            super::motion::Deformations::default()
        };
        animation.pose(&mut scene, self.still, &deformations);
        scene.frame = None;
        scene.add_emitters_of_file(self.path);
        if scene.lights.is_empty() {
            scene.warnings.push(format!(
                "{}: no [[light]] and no emissive material: only the background will be visible",
                self.path.display()
            ));
        }
        if !spp_given && crate::plan::Effects::of(&scene).samples_anything() {
            let fits = MAX_SAMPLES / (u64::from(image.width) * u64::from(image.height));
            image.spp = DEFAULT_DISTRIBUTION_SPP.min(u32::try_from(fits).unwrap_or(u32::MAX)).max(1);
            scene.image = image;
        }
        Ok((scene, animation))
    }

    /// `[animation]`: the frame range and the shutter.
    fn animation(&self, spec: Option<&Spanned<AnimationSpec>>) -> Result<(Option<(u32, u32)>, Shutter)> {
        let Some(a) = spec else { return Ok((None, Shutter::default())) };
        let a = a.get_ref();
        let frames = match &a.frames {
            Some(f) if f.get_ref()[0] > f.get_ref()[1] => {
                let [first, last] = *f.get_ref();
                return Err(self.at(f, format!("frames [{first}, {last}]: the first frame is after the last")));
            }
            Some(f) => Some((f.get_ref()[0], f.get_ref()[1])),
            None => None,
        };
        let shutter = match &a.shutter {
            Some(sh) => {
                let [open, close] = sh.get_ref().map(|x| x.0);
                if open > close || open.abs() > MAX_SHUTTER || close.abs() > MAX_SHUTTER {
                    let msg = format!(
                        "shutter [{open}, {close}] must open no later than it closes, both within                          {MAX_SHUTTER} frames of the frame's time"
                    );
                    return Err(self.at(sh, msg));
                }
                Shutter { open, close, segments: 1 }
            }
            None => Shutter::default(),
        };
        let segments = match &a.motion_segments {
            Some(m) if !(1..=MAX_MOTION_SEGMENTS).contains(m.get_ref()) => {
                let msg =
                    format!("motion_segments {} is out of range: it must be 1..={MAX_MOTION_SEGMENTS}", m.get_ref());
                return Err(self.at(m, msg));
            }
            Some(m) => *m.get_ref(),
            None => 1,
        };
        let shutter = Shutter { segments, ..shutter };
        Ok((frames, shutter))
    }

    /// A keyed `[camera]`: the lens from the table, the path from its `[[camera.key]]`s, each checked at its line.
    fn camera_path(&self, c: &Spanned<CameraSpec>) -> Result<(Camera, CameraPath)> {
        let s = c.get_ref();
        if s.eye.is_some() || s.look_at.is_some() {
            let msg = "a keyed camera takes eye and look_at from its [[camera.key]] tables, not from [camera]";
            let key = if s.eye.is_some() { "eye" } else { "look_at" };
            return Err(Error::at_line(self.path, self.key_line(c.span(), key), msg));
        }
        let up = s.up.map_or(Vec3::Y, |u| u.0);
        let fov_y = s.fov_y.as_ref().map_or(DEFAULT_FOV_Y, |f| f.get_ref().0);
        if let Some(f) = s.fov_y.as_ref().filter(|_| !(fov_y > 0.0 && fov_y < 180.0)) {
            return Err(self.at(f, format!("fov_y {fov_y} is out of range: it must be in (0, 180) degrees")));
        }
        let mut keys = Vec::with_capacity(s.key.len());
        for k in &s.key {
            let ks = k.get_ref();
            let key = CameraKey {
                time: ks.time.get_ref().0,
                eye: ks.eye.0,
                look_at: ks.look_at.0,
                up: ks.up.as_ref().map_or(up, |u| u.get_ref().0),
                fov_y: ks.fov_y.as_ref().map_or(fov_y, |f| f.get_ref().0),
            };
            if let Some(f) = ks.fov_y.as_ref().filter(|_| !(key.fov_y > 0.0 && key.fov_y < 180.0)) {
                let msg = format!("fov_y {} is out of range: it must be in (0, 180) degrees", key.fov_y);
                return Err(self.at(f, msg));
            }
            if key.look_at == key.eye {
                return Err(self.at(k, "camera key: eye and look_at are the same point"));
            }
            if super::motion::degenerate(&Camera { aperture: 0.0, focus_distance: 1.0, ..key_camera(&key) }) {
                let line = ks.up.as_ref().map_or(self.line(k.span()), |u| self.line(u.span()));
                return Err(Error::at_line(
                    self.path,
                    line,
                    "camera key: up is zero or parallel to the view direction",
                ));
            }
            if let Some(before) = keys.last().filter(|b: &&CameraKey| key.time <= b.time) {
                let msg = format!("camera key time {} is not after the key before it ({})", key.time, before.time);
                return Err(self.at(&ks.time, msg));
            }
            keys.push(key);
        }
        let path = CameraPath::new(keys, s.focus_distance.is_none()).map_err(|m| self.at(&s.key[0], m))?;
        if let Some((i, t)) = path.first_degenerate(64) {
            let msg = format!(
                "the camera path between this key and the next has no view at time {t}: eye meets look_at or up                  turns parallel to the view"
            );
            return Err(self.at(&s.key[i], msg));
        }
        let aperture = s.aperture.as_ref().map_or(0.0, |a| a.get_ref().0);
        if let Some(a) = s.aperture.as_ref().filter(|_| aperture < 0.0) {
            return Err(self.at(a, "aperture must not be negative"));
        }
        let focus_distance = s.focus_distance.as_ref().map_or(1.0, |f| f.get_ref().0);
        if let Some(f) = s.focus_distance.as_ref().filter(|_| focus_distance <= 0.0) {
            return Err(self.at(f, "focus_distance must be positive"));
        }
        let first = path.keys()[0];
        Ok((Camera { aperture, focus_distance, ..key_camera(&first) }, path))
    }

    /// An entry's `[[...key]]` tables as a keyed transform, checked at their lines.
    fn keyed_transform(&self, keys: &[Spanned<TransformKeySpec>]) -> Result<Option<KeyedTransform>> {
        if keys.is_empty() {
            return Ok(None);
        }
        let mut out: Vec<TransformKey> = Vec::with_capacity(keys.len());
        for k in keys {
            let ks = k.get_ref();
            let scale = ks.scale.as_ref().map_or(Vec3::ONE, |s| s.get_ref().0);
            if let Some(sc) = ks.scale.as_ref().filter(|_| scale.min_element() <= 0.0) {
                return Err(
                    self.at(sc, "a keyed scale must be positive on every axis (mirror with the entry's transform)")
                );
            }
            let key = TransformKey {
                time: ks.time.get_ref().0,
                translate: ks.translate.map_or(Vec3::ZERO, |v| v.0),
                rotate: ks.rotate.map_or(Vec3::ZERO, |v| v.0),
                scale,
            };
            if let Some(before) = out.last().filter(|b| key.time <= b.time) {
                let msg = format!("key time {} is not after the key before it ({})", key.time, before.time);
                return Err(self.at(&ks.time, msg));
            }
            out.push(key);
        }
        KeyedTransform::new(out).map(Some).map_err(|m| self.at(&keys[0], m))
    }

    /// Records the entry just added (`added`: its vertex and normal ranges) as moving, if it is keyed or a sequence.
    fn moving(
        &mut self,
        keys: &[Spanned<TransformKeySpec>],
        added: (Range<usize>, Range<usize>),
        sequence: Option<MeshSequence>,
        close: Option<(Vec<Vec3>, Vec<Vec3>)>,
    ) -> Result<()> {
        let transform = self.keyed_transform(keys)?;
        if transform.is_none() && sequence.is_none() && close.is_none() {
            return Ok(());
        }
        let (positions, normals) = added;
        let rest =
            (self.geometry.positions[positions.clone()].to_vec(), self.geometry.normals[normals.clone()].to_vec());
        let line = self.entry_line;
        self.entries.push(EntryMotion { positions, normals, transform, sequence, rest, close, line });
        Ok(())
    }

    /// One `[[light]]` table: a point light, or an area light whose geometry and material are added to the scene.
    fn light(&mut self, number: usize, l: &Spanned<LightSpec>) -> Result<Light> {
        let s = l.get_ref();
        let kind = s.kind.as_ref().map_or("point", |k| k.get_ref().as_str());
        let given = [
            ("position", s.position.is_some()),
            ("intensity", s.intensity.is_some()),
            ("origin", s.origin.is_some()),
            ("u", s.u.is_some()),
            ("v", s.v.is_some()),
            ("corners", s.corners.is_some()),
            ("center", s.center.is_some()),
            ("radius", s.radius.is_some()),
            ("subdivisions", s.subdivisions.is_some()),
            ("radiance", s.radiance.is_some()),
            ("transform", s.transform.is_some()),
        ];
        let (allowed, required): (&[&str], &[&str]) = match kind {
            "point" => (&["position", "intensity"], &["position", "intensity"]),
            "quad" => (&["origin", "u", "v", "radiance", "transform"], &["origin", "u", "v", "radiance"]),
            "triangle" => (&["corners", "radiance", "transform"], &["corners", "radiance"]),
            "sphere" => {
                (&["center", "radius", "subdivisions", "radiance", "transform"], &["center", "radius", "radiance"])
            }
            _ => {
                let msg = format!("unknown light type `{kind}`: expected point, quad, triangle or sphere");
                return Err(self.at(s.kind.as_ref().expect("only a given type can be unknown"), msg));
            }
        };
        if let Some((key, _)) = given.iter().find(|(key, set)| *set && !allowed.contains(key)) {
            let line = self.key_line(l.span(), key);
            return Err(Error::at_line(self.path, line, format!("key `{key}` does not apply to a `{kind}` light")));
        }
        if let Some((key, _)) = given.iter().find(|(key, set)| !*set && required.contains(key)) {
            return Err(self.at(l, format!("a `{kind}` light needs `{key}`")));
        }
        let v3 = |v: Option<V3>| v.map_or(Vec3::ZERO, |v| v.0);
        let piece = match kind {
            "point" => {
                let (position, intensity) = (v3(s.position), s.intensity.map_or(Vec3::ZERO, |c| c.0));
                return Ok(Light::Point(PointLight { position, intensity }));
            }
            "quad" => {
                let (u, v) = (v3(s.u), v3(s.v));
                if u.cross(v).length_squared() == 0.0 {
                    return Err(self.at(l, "light edges u and v are parallel or zero"));
                }
                shapes::quad(v3(s.origin), u, v)
            }
            "triangle" => {
                let [a, b, c] = s.corners.map(|c| c.map(|p| p.0)).expect("required above");
                if (b - a).cross(c - a).length_squared() == 0.0 {
                    return Err(self.at(l, "light corners are collinear: the triangle has no area"));
                }
                Geometry {
                    positions: vec![a, b, c],
                    indices: vec![[0, 1, 2]],
                    material_of: vec![0],
                    ..Geometry::default()
                }
            }
            _ => {
                let radius = s.radius.as_ref().expect("required above");
                if radius.get_ref().0 <= 0.0 {
                    return Err(self.at(radius, "radius must be positive"));
                }
                let level = match &s.subdivisions {
                    Some(l) if *l.get_ref() > MAX_SPHERE_LEVEL => {
                        return Err(self.at(l, format!("subdivisions must be 0..={MAX_SPHERE_LEVEL}")))
                    }
                    Some(l) => *l.get_ref(),
                    None => DEFAULT_SPHERE_LIGHT_LEVEL,
                };
                // Flat: the emitter is sampled by its triangles' area, and shading normals would only make its
                // seen radiance disagree with the light it gives.
                let mut sphere = shapes::icosphere(v3(s.center), radius.get_ref().0, level);
                sphere.flatten();
                sphere
            }
        };
        let radiance = s.radiance.map_or(Vec3::ZERO, |c| c.0);
        if radiance == Vec3::ZERO {
            let line = self.key_line(l.span(), "radiance");
            let msg = "radiance is 0: an area light must emit (remove the [[light]] to switch it off)";
            return Err(Error::at_line(self.path, line, msg));
        }
        let material = self.materials.len() as u32;
        self.materials.push(NamedMaterial { name: format!("light {number}"), material: Material::emitter(radiance) });
        let first = self.geometry.len();
        self.add(piece, &[material], s.transform.as_ref())?;
        // Checked where it is placed: corners that round together in 32 bits (a tiny light far from the origin) or
        // an area that overflows leave nothing to sample.
        let area: f64 =
            (first..self.geometry.len()).map(|t| crate::light::triangle_area(&self.geometry.triangle(t))).sum();
        if !crate::light::is_usable_area(area) {
            let msg = "the light has no usable area once placed: its corners round to a line in 32-bit floats or its \
                       area overflows";
            return Err(Error::at_line(self.path, self.entry_line, msg));
        }
        Ok(Light::Area(AreaLight { material }))
    }

    fn material(&self, m: &Spanned<MaterialSpec>) -> Result<Material> {
        let s = m.get_ref();
        let kind = s.kind.get_ref().as_str();
        let given = [
            ("kd", s.kd.is_some()),
            ("ks", s.ks.is_some()),
            ("ns", s.ns.is_some()),
            ("kr", s.kr.is_some()),
            ("emission", s.emission.is_some()),
            ("ior", s.ior.is_some()),
            ("tint", s.tint.is_some()),
            ("roughness", s.roughness.is_some()),
        ];
        let allowed: &[&str] = match kind {
            "phong" => &["kd", "ks", "ns", "kr", "emission"],
            "glossy" => &["kd", "ks", "ns", "emission"],
            "diffuse" => &["kd", "emission"],
            "mirror" => &["kr"],
            "dielectric" => &["ior", "tint", "roughness"],
            _ => {
                let msg =
                    format!("unknown material type `{kind}`: expected phong, glossy, diffuse, mirror or dielectric");
                return Err(self.at(&s.kind, msg));
            }
        };
        if let Some((key, _)) = given.iter().find(|(key, set)| *set && !allowed.contains(key)) {
            let line = self.key_line(m.span(), key);
            return Err(Error::at_line(self.path, line, format!("key `{key}` does not apply to a `{kind}` material")));
        }
        let rgb = |c: Option<Rgb>, d: f32| c.map_or(Vec3::splat(d), |c| c.0);
        if let Some(ns) = s.ns.as_ref().filter(|ns| !(0.0..=MAX_PHONG_EXPONENT).contains(&ns.get_ref().0)) {
            let msg =
                format!("ns {} is out of range: it must be in [0, {MAX_PHONG_EXPONENT:e}]", short(ns.get_ref().0));
            return Err(self.at(ns, msg));
        }
        if let Some(ior) = s.ior.as_ref().filter(|ior| ior.get_ref().0 <= 0.0) {
            return Err(self.at(ior, "ior must be positive"));
        }
        if let Some(r) = s.roughness.as_ref().filter(|r| !(0.0..=1.0).contains(&r.get_ref().0)) {
            return Err(self.at(r, format!("roughness {} is out of range: it must be in [0, 1]", r.get_ref().0)));
        }
        let ns = s.ns.as_ref().map_or(32.0, |v| v.get_ref().0);
        Ok(match kind {
            "mirror" => Material::Mirror(Mirror { kr: rgb(s.kr, 1.0) }),
            "dielectric" => Material::Dielectric(Dielectric {
                ior: s.ior.as_ref().map_or(1.5, |v| v.get_ref().0),
                tint: rgb(s.tint, 1.0),
                roughness: s.roughness.as_ref().map_or(0.0, |v| v.get_ref().0),
            }),
            "glossy" => {
                Material::Glossy(Glossy { kd: rgb(s.kd, 0.0), ks: rgb(s.ks, 1.0), ns, emission: rgb(s.emission, 0.0) })
            }
            _ => Material::Phong(Phong {
                kd: rgb(s.kd, 0.7),
                ks: rgb(s.ks, 0.0),
                ns,
                kr: rgb(s.kr, 0.0),
                emission: rgb(s.emission, 0.0),
            }),
        })
    }

    /// The scene material a shape names, or the default grey one.
    fn material_id(&mut self, name: Option<&Spanned<String>>) -> Result<u32> {
        let Some(name) = name else {
            return Ok(*self.default_material.get_or_insert_with(|| {
                let m = NamedMaterial { name: DEFAULT_MATERIAL_NAME.into(), material: Material::default_diffuse() };
                self.materials.push(m);
                (self.materials.len() - 1) as u32
            }));
        };
        match self.by_name.get(name.get_ref().as_str()) {
            Some(&id) => Ok(id),
            None => Err(self.at(name, format!("unknown material `{}`: no [materials.{0}] table", name.get_ref()))),
        }
    }

    /// Transforms `piece` and appends it, mapping its local material slots through `slots`.
    /// Returns the ranges of the scene's positions and normals the entry took.
    fn add(
        &mut self,
        mut piece: Geometry,
        slots: &[u32],
        transform: Option<&TransformSpec>,
    ) -> Result<(Range<usize>, Range<usize>)> {
        if let Some(t) = transform {
            self.apply(t, &mut piece)?;
        }
        // Finite inputs can still overflow (a huge shape, a huge scale): the renderer must never see inf.
        if piece.positions.iter().any(|p| !p.is_finite()) {
            let msg = "the entry's vertices overflow to infinity: size, scale or position is too large";
            return Err(Error::at_line(self.path, self.entry_line, msg));
        }
        let (g, p) = (&self.geometry, &piece);
        if g.positions.len() + p.positions.len() > u32::MAX as usize
            || g.normals.len() + p.normals.len() > u32::MAX as usize
        {
            return Err(Error::invalid(self.path, "the scene has more than 2^32 vertices"));
        }
        // Slots come from the shape or the OBJ loader, which only use slots they declared.
        let (p0, n0) = (self.geometry.positions.len(), self.geometry.normals.len());
        self.geometry.append(&piece, |m| slots.get(m as usize).copied().unwrap_or(0));
        Ok((p0..self.geometry.positions.len(), n0..self.geometry.normals.len()))
    }

    fn placement(&self, t: &TransformSpec) -> Result<Placement> {
        let scale = t.scale.as_ref().map_or(Vec3::ONE, |s| s.get_ref().0);
        // Per axis, not by the product, which underflows to 0 for small scales that are fine.
        if let Some(s) = t.scale.as_ref().filter(|_| scale.cmpeq(Vec3::ZERO).any()) {
            return Err(self.at(s, "scale must not be zero on any axis"));
        }
        let r = t.rotate.map_or(Vec3::ZERO, |r| r.0 * std::f32::consts::PI / 180.0);
        let rotation = Quat::from_rotation_z(r.z) * Quat::from_rotation_y(r.y) * Quat::from_rotation_x(r.x);
        let matrix = Mat4::from_scale_rotation_translation(scale, rotation, t.translate.map_or(Vec3::ZERO, |v| v.0));
        Ok(Placement { matrix, rotation, scale })
    }

    fn apply(&self, t: &TransformSpec, piece: &mut Geometry) -> Result<()> {
        let placement = self.placement(t)?;
        let scale = placement.scale;
        // Normals go through the inverse transpose of the linear part, which for rotate-after-scale is the rotation
        // after the inverse scale. One that degenerates becomes zero, which shades its triangle flat.
        for p in &mut piece.positions {
            *p = placement.matrix.transform_point3(*p);
        }
        for n in &mut piece.normals {
            *n = (placement.rotation * (*n / scale)).normalize_or_zero();
        }
        // A mirroring scale turns counter-clockwise faces clockwise; swapping two corners keeps them facing out.
        if scale.cmplt(Vec3::ZERO).bitmask().count_ones() % 2 == 1 {
            for tri in piece.indices.iter_mut().chain(&mut piece.normal_indices) {
                tri.swap(1, 2);
            }
        }
        Ok(())
    }

    fn mesh(&mut self, m: &MeshSpec) -> Result<()> {
        let pattern = self.base.join(m.path.get_ref());
        let sequence = match (&m.frames, m.path.get_ref().contains('#')) {
            (None, false) => None,
            (None, true) => {
                let msg =
                    format!("mesh path {} has a `#` frame pattern but no `frames = [first, last]`", m.path.get_ref());
                return Err(self.at(&m.path, msg));
            }
            (Some(f), false) => {
                let msg = "`frames` needs a mesh path with a `#` run for the frame number, e.g. wave.####.obj";
                return Err(self.at(f, msg));
            }
            (Some(f), true) => {
                let [first, last] = *f.get_ref();
                if first > last {
                    return Err(self.at(f, format!("frames [{first}, {last}]: the first frame is after the last")));
                }
                Some((first, last))
            }
        };
        let path = match sequence {
            Some((first, last)) => frame_path(&pattern, self.still.clamp(first, last)).unwrap_or(pattern.clone()),
            None => pattern.clone(),
        };
        // A mesh the scene names but that cannot be opened is the scene's error: say where it is named, what it
        // says, and where that led, since relative paths go through the scene's directory and `root`. Errors in
        // the mesh's contents name the mesh's own file and line.
        let mut obj = match load_obj(&path) {
            Err(Error::Io { path: failed, source }) if failed == path => {
                let what = match source.kind() {
                    std::io::ErrorKind::NotFound => "not found".to_string(),
                    _ => format!("cannot be read: {source}"),
                };
                let msg = format!("mesh {} (resolved {}) {what}", m.path.get_ref(), resolved(&path).display());
                return Err(self.at(&m.path, msg));
            }
            loaded => loaded?,
        };
        self.warnings.extend(obj.warnings);
        if m.smooth == Some(false) {
            obj.geometry.flatten();
        }
        let reflection = match &m.reflection {
            None => MtlReflection::Mirror,
            Some(r) => match r.get_ref().as_str() {
                "mirror" => MtlReflection::Mirror,
                "glossy" => MtlReflection::Glossy,
                other => return Err(self.at(r, format!("unknown reflection `{other}`: expected mirror or glossy"))),
            },
        };
        if reflection == MtlReflection::Glossy {
            make_glossy(&mut obj.materials);
        }
        let slots: Vec<u32> = match &m.material {
            Some(name) => vec![self.material_id(Some(name))?; obj.materials.len()],
            None => {
                let first = self.materials.len() as u32;
                self.materials.extend(obj.materials);
                (first..self.materials.len() as u32).collect()
            }
        };
        // A sequence's files, and a shutter-close mesh, are checked against this one's topology and placed alike.
        let placement = m.transform.as_ref().map_or(Ok(Placement::IDENTITY), |t| self.placement(t))?;
        let like_this = |pattern: PathBuf, (first, last): (u32, u32)| MeshSequence {
            pattern,
            first,
            last,
            placement,
            smooth: m.smooth != Some(false),
            reference: path.clone(),
            vertices: obj.geometry.positions.len(),
            indices: obj.geometry.indices.clone(),
            normal_indices: obj.geometry.normal_indices.clone(),
            normals: obj.geometry.normals.len(),
        };
        let sequence = sequence.map(|frames| like_this(pattern, frames));
        let close = match &m.shutter_close {
            None => None,
            Some(c) if sequence.is_some() => {
                return Err(self.at(c, "shutter_close and a mesh sequence (`frames`) cannot both move one mesh"));
            }
            Some(c) => {
                let close_path = self.base.join(c.get_ref());
                Some(like_this(close_path.clone(), (0, 0)).load(&close_path)?)
            }
        };
        let added = self.add(obj.geometry, &slots, m.transform.as_ref())?;
        self.moving(&m.key, added, sequence, close)
    }

    fn sphere(&mut self, s: &SphereSpec) -> Result<()> {
        if s.radius.get_ref().0 <= 0.0 {
            return Err(self.at(&s.radius, "radius must be positive"));
        }
        let level = s.subdivisions.as_ref().map_or(Ok(DEFAULT_SPHERE_LEVEL), |l| {
            let ok = *l.get_ref() <= MAX_SPHERE_LEVEL;
            ok.then_some(*l.get_ref()).ok_or_else(|| self.at(l, format!("subdivisions must be 0..={MAX_SPHERE_LEVEL}")))
        })?;
        let id = self.material_id(s.material.as_ref())?;
        let mut sphere = shapes::icosphere(s.center.0, s.radius.get_ref().0, level);
        if s.smooth == Some(false) {
            sphere.flatten();
        }
        let added = self.add(sphere, &[id], s.transform.as_ref())?;
        self.moving(&s.key, added, None, None)
    }

    fn checker(&mut self, c: &CheckerSpec) -> Result<()> {
        if c.size.get_ref().0 <= 0.0 {
            return Err(self.at(&c.size, "size must be positive"));
        }
        let tiles = c.tiles.as_ref().map_or(Ok(DEFAULT_CHECKER_TILES), |t| {
            let ok = (1..=MAX_CHECKER_TILES).contains(t.get_ref());
            ok.then_some(*t.get_ref()).ok_or_else(|| self.at(t, format!("tiles must be 1..={MAX_CHECKER_TILES}")))
        })?;
        let slots = [self.material_id(Some(&c.materials[0]))?, self.material_id(Some(&c.materials[1]))?];
        let added =
            self.add(shapes::checkerboard(c.center.0, c.size.get_ref().0, tiles), &slots, c.transform.as_ref())?;
        self.moving(&c.key, added, None, None)
    }

    fn cuboid(&mut self, b: &BoxSpec) -> Result<()> {
        let size = b.size.get_ref().0;
        if size.min_element() <= 0.0 {
            return Err(self.at(&b.size, "size must be positive on every axis"));
        }
        let id = self.material_id(b.material.as_ref())?;
        let added = self.add(shapes::cuboid(b.center.0, size), &[id], b.transform.as_ref())?;
        self.moving(&b.key, added, None, None)
    }

    fn quad(&mut self, q: &QuadSpec) -> Result<()> {
        if q.u.0.cross(q.v.0).length_squared() == 0.0 {
            return Err(Error::at_line(self.path, self.entry_line, "quad edges u and v are parallel or zero"));
        }
        let id = self.material_id(q.material.as_ref())?;
        let added = self.add(shapes::quad(q.origin.0, q.u.0, q.v.0), &[id], q.transform.as_ref())?;
        self.moving(&q.key, added, None, None)
    }

    fn camera(&self, c: &Spanned<CameraSpec>) -> Result<Camera> {
        let s = c.get_ref();
        let (Some(eye), Some(look_at)) = (s.eye, s.look_at) else {
            let missing = if s.eye.is_none() { "eye" } else { "look_at" };
            return Err(self.at(c, format!("[camera] needs `{missing}` (or [[camera.key]] tables for a path)")));
        };
        let (eye, look_at, up) = (eye.0, look_at.0, s.up.map_or(Vec3::Y, |u| u.0));
        let view = look_at - eye;
        if view.length_squared() == 0.0 {
            return Err(self.at(c, "camera eye and look_at are the same point"));
        }
        if view.cross(up).length_squared() <= 1e-12 * view.length_squared() * up.length_squared() {
            return Err(self.at(c, "camera up is zero or parallel to the view direction"));
        }
        let fov_y = s.fov_y.as_ref().map_or(DEFAULT_FOV_Y, |f| f.get_ref().0);
        if let Some(f) = s.fov_y.as_ref().filter(|_| !(fov_y > 0.0 && fov_y < 180.0)) {
            return Err(self.at(f, format!("fov_y {fov_y} is out of range: it must be in (0, 180) degrees")));
        }
        let aperture = s.aperture.as_ref().map_or(0.0, |a| a.get_ref().0);
        if let Some(a) = s.aperture.as_ref().filter(|_| aperture < 0.0) {
            return Err(self.at(a, "aperture must not be negative"));
        }
        let focus_distance = s.focus_distance.as_ref().map_or(view.length(), |f| f.get_ref().0);
        if let Some(f) = s.focus_distance.as_ref().filter(|_| focus_distance <= 0.0) {
            return Err(self.at(f, "focus_distance must be positive"));
        }
        Ok(Camera { eye, look_at, up, fov_y, aperture, focus_distance })
    }

    /// Refuses a finite but absurd lens (`aperture` or `focus_distance` near the 32-bit range) whose camera rays
    /// would overflow: from the rim of the lens through the image's corners, their direction must stay a unit vector,
    /// or every camera ray would be a silent miss.
    fn check_lens(&self, c: &Spanned<CameraSpec>, camera: &Camera, image: &ImageSettings) -> Result<()> {
        if camera.aperture <= 0.0 {
            return Ok(());
        }
        let (w, h) = (image.width as f32, image.height as f32);
        let corners = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (w / 2.0, h / 2.0)];
        let rim = [(0.0, 0.5), (1.0, 0.5), (0.5, 0.0), (0.5, 1.0), (0.5, 0.5)];
        let overflows = |camera: &Camera| {
            let frame = crate::generate::CameraFrame::new(camera, image.width, image.height);
            corners.iter().any(|&(x, y)| {
                let d = frame.direction(x, y);
                rim.iter().any(|&(u, v)| {
                    let (origin, dir) = frame.thin_lens(d, u, v);
                    !origin.is_finite() || !dir.is_finite() || (dir.length() - 1.0).abs() > 1e-3
                })
            })
        };
        if overflows(camera) {
            let s = c.get_ref();
            // Blame the focus distance when the same lens focused on look_at would be fine.
            let at_look_at = Camera { focus_distance: (camera.look_at - camera.eye).length(), ..camera.clone() };
            let focus = s.focus_distance.as_ref().filter(|_| !overflows(&at_look_at)).map(|f| f.span());
            let at = focus.or(s.aperture.as_ref().map(|a| a.span()));
            let msg = format!(
                "aperture {} with focus_distance {} makes camera rays overflow 32-bit floats",
                short(camera.aperture),
                short(camera.focus_distance)
            );
            return Err(Error::at_line(self.path, self.line(at.unwrap_or(c.span())), msg));
        }
        Ok(())
    }

    /// The image settings, and whether the file gave `spp` (without it, [`Builder::build`] picks one).
    fn image(&self, spec: Option<&Spanned<ImageSpec>>) -> Result<(ImageSettings, bool)> {
        let mut image = ImageSettings::default();
        let Some(spec) = spec else { return Ok((image, false)) };
        let s = spec.get_ref();
        for (value, slot, max, name) in [
            (&s.width, &mut image.width, MAX_IMAGE_SIDE, "width"),
            (&s.height, &mut image.height, MAX_IMAGE_SIDE, "height"),
            (&s.spp, &mut image.spp, MAX_SPP, "spp"),
        ] {
            if let Some(v) = value {
                if !(1..=max).contains(v.get_ref()) {
                    return Err(self.at(v, format!("{name} {} is out of range: it must be 1..={max}", v.get_ref())));
                }
                *slot = *v.get_ref();
            }
        }
        if let Some(name) = &s.sampler {
            image.sampler = name.get_ref().parse().map_err(|m: String| self.at(name, m))?;
        }
        image.validate().map_err(|m| self.at(spec, m))?;
        Ok((image, s.spp.is_some()))
    }

    fn tree(&self, spec: Option<&RenderSpec>) -> Result<TreeSettings> {
        let mut tree = TreeSettings::default();
        let Some(s) = spec else { return Ok(tree) };
        if let Some(d) = &s.max_depth {
            if *d.get_ref() > MAX_DEPTH_LIMIT {
                return Err(self.at(d, format!("max_depth {} is more than the limit {MAX_DEPTH_LIMIT}", d.get_ref())));
            }
            tree.max_depth = *d.get_ref();
        }
        if let Some(c) = &s.cutoff {
            if !(0.0..=1.0).contains(&c.get_ref().0) {
                return Err(self.at(c, format!("cutoff {} is out of range: it must be in [0, 1]", c.get_ref().0)));
            }
            tree.cutoff = c.get_ref().0;
        }
        for (value, slot, name) in [
            (&s.light_samples, &mut tree.light_samples, "light_samples"),
            (&s.glossy_samples, &mut tree.glossy_samples, "glossy_samples"),
        ] {
            if let Some(n) = value {
                if !(1..=MAX_BRANCHING).contains(n.get_ref()) {
                    let msg = format!("{name} {} is out of range: it must be 1..={MAX_BRANCHING}", n.get_ref());
                    return Err(self.at(n, msg));
                }
                *slot = *n.get_ref();
            }
        }
        Ok(tree)
    }
}
