//! Motion: camera paths, keyed rigid transforms, mesh sequences and the shutter, and the frames they make.
//!
//! Time is measured in **frames**: frame `f` of `raystream render --frames A..B` is posed at time `f`, and its
//! shutter is open over `[f + open, f + close]` ([`Shutter`]). Keys are placed at times in frames too (they may be
//! fractional). Between keys, points (eye, look-at, up, translation, rotation angles) follow a Catmull-Rom spline
//! through the keys (the finite-difference tangents of a non-uniform Catmull-Rom, one-sided at the first and last
//! key, so that two keys give a straight line at constant speed); field of view and scale are interpolated
//! linearly. Before the first key and after the last, the first or last key holds.
//!
//! The camera is interpolated at every camera ray's own time when the shutter is open and the camera moves over it
//! (camera motion blur, [`CameraMotion`]). Geometry is posed at the frame's time ([`Scene::geometry`]) and, when
//! some of it moves while the shutter is open, also at `segments + 1` keys spread evenly over the shutter
//! ([`ShutterGeometry`]): each ray meets the moving triangles interpolated linearly between the two keys around
//! its own time (object motion blur, [`crate::bvh::motion`]). Over a shutter a mesh sequence is interpolated
//! linearly between the files of the frames around each key's time, and an entry with vertices at shutter open and
//! close (`shutter_close`) linearly between the two.

use glam::{Mat4, Quat, Vec3};

use super::{Camera, Scene};
use crate::bvh::motion::{lerp, ShutterTimes};

/// One key of a camera path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraKey {
    /// Time of the key, in frames.
    pub time: f32,
    /// Eye position.
    pub eye: Vec3,
    /// The point at the image centre.
    pub look_at: Vec3,
    /// Up direction.
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y: f32,
}

/// A keyed camera: at least two keys at strictly increasing times, interpolated as the module notes say.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraPath {
    keys: Vec<CameraKey>,
    /// True when the plane of focus follows `look_at` (the file gave no `focus_distance`).
    focus_on_look_at: bool,
}

/// The camera of one frame over its shutter: what camera motion blur needs. A [`Scene`] carries one in
/// [`Scene::camera_motion`]; the render interpolates the camera at each camera ray's time in `[open, close]`.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraMotion {
    /// The path.
    pub path: CameraPath,
    /// Time the shutter opens, in frames.
    pub open: f32,
    /// Time the shutter closes, in frames; `close == open` is an instant (no blur).
    pub close: f32,
}

impl CameraMotion {
    /// True when the camera moves while the shutter is open: only then is a time sampled per camera ray.
    pub fn blurs(&self) -> bool {
        self.close > self.open && self.path.moves_between(self.open, self.close)
    }

    /// The camera at time `t` (in `[open, close]`), with `base`'s lens.
    pub fn camera_at(&self, t: f32, base: &Camera) -> Camera {
        self.path.camera_at(t, base)
    }
}

/// The shutter of every frame, as offsets from the frame's time in frames: `[0, 0.5]` is a 180-degree shutter
/// opening at the frame's time. `open == close` (the default) takes no time: nothing is blurred.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shutter {
    /// Offset of the opening from the frame's time, in frames.
    pub open: f32,
    /// Offset of the closing, at least `open`.
    pub close: f32,
    /// Moving geometry is keyed at `segments + 1` instants over the shutter and interpolated linearly between
    /// them (`[animation] motion_segments`); 0 is taken as 1 (keys at open and close only).
    pub segments: u32,
}

/// The geometry over one frame's open shutter, when some of it moves then: every vertex and shading normal of
/// [`Scene::geometry`] at each key of [`ShutterGeometry::times`]. Triangles whose corners are the same at every key
/// are static; the others are interpolated at each ray's time between the keys around it.
#[derive(Clone, Debug, PartialEq)]
pub struct ShutterGeometry {
    /// The shutter, in frames, and its segments.
    pub times: ShutterTimes,
    /// Per key, every vertex position (as [`super::Geometry::positions`]).
    pub positions: Vec<Vec<Vec3>>,
    /// Per key, every shading normal (as [`super::Geometry::normals`]).
    pub normals: Vec<Vec<Vec3>>,
}

impl ShutterGeometry {
    /// The triangles of `geometry` (whose topology this is of) that move over the shutter, increasing.
    pub fn moving_triangles(&self, geometry: &super::Geometry) -> Vec<u32> {
        let first = &self.positions[0];
        let moves = |v: u32| self.positions[1..].iter().any(|p| p[v as usize] != first[v as usize]);
        (0..geometry.len() as u32).filter(|&i| geometry.indices[i as usize].iter().any(|&v| moves(v))).collect()
    }

    /// The corners of triangle `triangle` of `geometry` at every key.
    pub fn keyed_corners(&self, geometry: &super::Geometry, triangle: u32) -> Vec<[Vec3; 3]> {
        let [a, b, c] = geometry.indices[triangle as usize];
        self.positions.iter().map(|p| [p[a as usize], p[b as usize], p[c as usize]]).collect()
    }
}

/// A cubic Hermite segment from `p1` (tangent `m1`) to `p2` (tangent `m2`) over a parameter `s` in `[0, 1]`, the
/// tangents already scaled by the segment's length in time. Written as `p1` plus increments, so that equal keys
/// give exactly `p1` (no rounding of `h00 p + h01 p`).
#[inline]
fn hermite(p1: Vec3, p2: Vec3, m1: Vec3, m2: Vec3, s: f32) -> Vec3 {
    let (s2, s3) = (s * s, s * s * s);
    let h01 = 3.0 * s2 - 2.0 * s3;
    let h10 = s3 - 2.0 * s2 + s;
    let h11 = s3 - s2;
    p1 + (p2 - p1) * h01 + m1 * h10 + m2 * h11
}

/// Where time `t` falls among increasing `times`: the segment `i` (from key `i` to key `i + 1`) and the
/// parameter in it, or `None` before the first key (`Some((0, 0))`-like holds are the caller's) and after the last.
enum Place {
    /// Before the first key or at it.
    First,
    /// After the last key or at it.
    Last,
    /// In segment `i` at parameter `s` in `(0, 1)`... or `[0, 1)`.
    In(usize, f32),
}

fn place(times: impl Fn(usize) -> f32, n: usize, t: f32) -> Place {
    if n < 2 || t.is_nan() || t <= times(0) {
        return Place::First;
    }
    if t >= times(n - 1) {
        return Place::Last;
    }
    // Keys are few; a linear search is as fast as any and has no edge cases.
    let i = (0..n - 1).find(|&i| t < times(i + 1)).unwrap_or(n - 2);
    let (t0, t1) = (times(i), times(i + 1));
    Place::In(i, ((t - t0) / (t1 - t0)).clamp(0.0, 1.0))
}

/// The Catmull-Rom value at `t` of the points `p(k)` keyed at `times(k)`, `n >= 1` keys.
fn catmull_rom(times: impl Fn(usize) -> f32, p: impl Fn(usize) -> Vec3, n: usize, t: f32) -> Vec3 {
    match place(&times, n, t) {
        Place::First => p(0),
        Place::Last => p(n - 1),
        Place::In(i, s) => {
            let dt = times(i + 1) - times(i);
            // Finite-difference tangents (per frame), one-sided at the ends; zero when the neighbours are equal.
            let tangent = |k: usize| {
                let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                let d = p(b) - p(a);
                if d == Vec3::ZERO {
                    Vec3::ZERO
                } else {
                    d / (times(b) - times(a))
                }
            };
            hermite(p(i), p(i + 1), tangent(i) * dt, tangent(i + 1) * dt, s)
        }
    }
}

/// The linear interpolation at `t` of `v(k)` keyed at `times(k)`; equal neighbours give exactly their value.
fn linear<T>(times: impl Fn(usize) -> f32, v: impl Fn(usize) -> T, n: usize, t: f32) -> T
where
    T: Copy + PartialEq + std::ops::Sub<Output = T> + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    match place(&times, n, t) {
        Place::First => v(0),
        Place::Last => v(n - 1),
        Place::In(i, s) if v(i) == v(i + 1) => {
            let _ = s;
            v(i)
        }
        Place::In(i, s) => v(i) + (v(i + 1) - v(i)) * s,
    }
}

/// The keys whose values shape the path over `[a, b]`: the segments overlapping it and, for their tangents, one key
/// on either side. The path is constant over `[a, b]` when these are all equal.
fn keys_shaping(times: impl Fn(usize) -> f32, n: usize, a: f32, b: f32) -> std::ops::Range<usize> {
    // Values hold outside the keys: an interval wholly before the first key or after the last is that key's alone.
    if b <= times(0) {
        return 0..1;
    }
    if a >= times(n - 1) {
        return n - 1..n;
    }
    let first = (0..n).rev().find(|&k| times(k) <= a).unwrap_or(0);
    let last = (0..n).find(|&k| times(k) >= b).unwrap_or(n - 1);
    first.saturating_sub(1)..(last + 2).min(n)
}

impl CameraPath {
    /// A path through `keys`, checked: at least two, at strictly increasing finite times. The other checks (zero
    /// up, fov range) are the scene file's, which knows the lines.
    pub fn new(keys: Vec<CameraKey>, focus_on_look_at: bool) -> std::result::Result<CameraPath, String> {
        if keys.len() < 2 {
            return Err(format!(
                "a camera path needs at least 2 keys, not {} (a still camera is [camera] eye and look_at)",
                keys.len()
            ));
        }
        if let Some(w) =
            keys.windows(2).find(|w| w[1].time.partial_cmp(&w[0].time) != Some(std::cmp::Ordering::Greater))
        {
            return Err(format!("key times must increase: {} follows {}", w[1].time, w[0].time));
        }
        Ok(CameraPath { keys, focus_on_look_at })
    }

    /// The keys, in time order.
    pub fn keys(&self) -> &[CameraKey] {
        &self.keys
    }

    /// Time of the first key and of the last.
    pub fn span(&self) -> (f32, f32) {
        (self.keys[0].time, self.keys[self.keys.len() - 1].time)
    }

    /// The camera at time `t`: eye, look-at and up on their Catmull-Rom splines, `fov_y` linear; aperture from
    /// `base`, and the focus distance too unless it follows `look_at`.
    pub fn camera_at(&self, t: f32, base: &Camera) -> Camera {
        let (k, n) = (&self.keys, self.keys.len());
        let time = |i: usize| k[i].time;
        let eye = catmull_rom(time, |i| k[i].eye, n, t);
        let look_at = catmull_rom(time, |i| k[i].look_at, n, t);
        let up = catmull_rom(time, |i| k[i].up, n, t);
        let fov_y = linear(time, |i| k[i].fov_y, n, t);
        let focus_distance = if self.focus_on_look_at { (look_at - eye).length() } else { base.focus_distance };
        Camera { eye, look_at, up, fov_y, aperture: base.aperture, focus_distance }
    }

    /// True when the camera is not the same at every time of `[a, b]`.
    pub fn moves_between(&self, a: f32, b: f32) -> bool {
        let k = &self.keys;
        let range = keys_shaping(|i| k[i].time, k.len(), a, b);
        let first = k[range.start];
        k[range]
            .iter()
            .any(|key| (key.eye, key.look_at, key.up, key.fov_y) != (first.eye, first.look_at, first.up, first.fov_y))
    }

    /// The first time, sampling each segment at `steps` points, where the interpolated camera has no valid frame
    /// (eye on look-at, up zero or parallel to the view, fov out of (0, 180)): the keys can all be fine while the
    /// spline between them passes through such a camera.
    pub fn first_degenerate(&self, steps: u32) -> Option<(usize, f32)> {
        let base =
            Camera { eye: Vec3::ZERO, look_at: Vec3::Z, up: Vec3::Y, fov_y: 45.0, aperture: 0.0, focus_distance: 1.0 };
        for i in 0..self.keys.len() - 1 {
            let (t0, t1) = (self.keys[i].time, self.keys[i + 1].time);
            for s in 0..=steps {
                let t = t0 + (t1 - t0) * s as f32 / steps as f32;
                if degenerate(&self.camera_at(t, &base)) {
                    return Some((i, t));
                }
            }
        }
        None
    }
}

/// True when `camera` has no view frame: the tests of the scene file's `[camera]`.
pub fn degenerate(camera: &Camera) -> bool {
    let view = camera.look_at - camera.eye;
    let (v2, u2) = (view.length_squared(), camera.up.length_squared());
    !(v2 > 0.0 && v2.is_finite())
        || view.cross(camera.up).length_squared() <= 1e-12 * v2 * u2
        || !(camera.fov_y > 0.0 && camera.fov_y < 180.0)
}

/// One key of a keyed transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransformKey {
    /// Time of the key, in frames.
    pub time: f32,
    /// Translation.
    pub translate: Vec3,
    /// Rotations in degrees about x, then y, then z.
    pub rotate: Vec3,
    /// Scale per axis, positive.
    pub scale: Vec3,
}

/// A rigid (or scaling) motion: `p' = T(t) Rz(t) Ry(t) Rx(t) S(t) p`, applied after the entry's own placement.
/// Translation and angles follow Catmull-Rom splines (so angles may wind past 360 degrees), scale is linear.
#[derive(Clone, Debug, PartialEq)]
pub struct KeyedTransform {
    keys: Vec<TransformKey>,
}

impl KeyedTransform {
    /// A keyed transform through `keys`: at least two, at strictly increasing times, with positive scales.
    pub fn new(keys: Vec<TransformKey>) -> std::result::Result<KeyedTransform, String> {
        if keys.len() < 2 {
            return Err(format!("a keyed transform needs at least 2 keys, not {}", keys.len()));
        }
        if let Some(w) =
            keys.windows(2).find(|w| w[1].time.partial_cmp(&w[0].time) != Some(std::cmp::Ordering::Greater))
        {
            return Err(format!("key times must increase: {} follows {}", w[1].time, w[0].time));
        }
        Ok(KeyedTransform { keys })
    }

    /// The keys.
    pub fn keys(&self) -> &[TransformKey] {
        &self.keys
    }

    /// The transform at time `t`: the matrix for points and the rotation and scale normals go through.
    pub fn at(&self, t: f32) -> (Mat4, Quat, Vec3) {
        let (k, n) = (&self.keys, self.keys.len());
        let time = |i: usize| k[i].time;
        let translate = catmull_rom(time, |i| k[i].translate, n, t);
        let r = catmull_rom(time, |i| k[i].rotate, n, t) * (std::f32::consts::PI / 180.0);
        let scale = linear(time, |i| k[i].scale, n, t);
        let rotation = Quat::from_rotation_z(r.z) * Quat::from_rotation_y(r.y) * Quat::from_rotation_x(r.x);
        (Mat4::from_scale_rotation_translation(scale, rotation, translate), rotation, scale)
    }
}

/// What moves in one geometry entry: its vertices `positions` (and shading normals `normals`) of
/// [`Scene::geometry`], keyed rigidly, replaced from a mesh sequence, or both.
#[derive(Clone, Debug, PartialEq)]
pub struct EntryMotion {
    /// The entry's vertices in the scene's positions.
    pub positions: std::ops::Range<usize>,
    /// The entry's shading normals in the scene's normals.
    pub normals: std::ops::Range<usize>,
    /// The keyed transform, if any.
    pub transform: Option<KeyedTransform>,
    /// The mesh sequence, if any.
    pub sequence: Option<MeshSequence>,
    /// The entry's vertices and normals at rest (placed by its static `transform`), which the keyed one moves.
    pub rest: (Vec<Vec3>, Vec<Vec3>),
    /// Vertices and normals at shutter close (`shutter_close`, placed likewise): the entry deforms linearly from
    /// `rest` at each frame's shutter open to these at its close.
    pub close: Option<(Vec<Vec3>, Vec<Vec3>)>,
    /// The line of the entry in its scene file, for messages.
    pub line: usize,
}

/// A static placement (a scene file's `transform`): the matrix for points, and the rotation and scale that shading
/// normals go through (the inverse transpose of the linear part).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// `T * Rz * Ry * Rx * S`.
    pub matrix: Mat4,
    /// `Rz * Ry * Rx`.
    pub rotation: Quat,
    /// `S`, per axis.
    pub scale: Vec3,
}

impl Placement {
    /// No change.
    pub const IDENTITY: Placement = Placement { matrix: Mat4::IDENTITY, rotation: Quat::IDENTITY, scale: Vec3::ONE };

    /// Moves `positions` and turns `normals` (renormalised; a degenerate one becomes zero, which shades flat).
    pub fn place(&self, positions: &mut [Vec3], normals: &mut [Vec3]) {
        if *self == Placement::IDENTITY {
            return;
        }
        for p in positions {
            *p = self.matrix.transform_point3(*p);
        }
        for n in normals {
            *n = (self.rotation * (*n / self.scale)).normalize_or_zero();
        }
    }
}

/// A deforming mesh: one OBJ per frame with the same topology, named by a `#` pattern.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshSequence {
    /// The path pattern as resolved, with a run of `#` for the frame number (zero-padded to the run's length).
    pub pattern: std::path::PathBuf,
    /// The first and last frame that have a file; frames outside hold the nearest.
    pub first: u32,
    /// See `first`.
    pub last: u32,
    /// The entry's static `transform`.
    pub placement: Placement,
    /// False when the entry says `smooth = false` (the files' normals are dropped).
    pub smooth: bool,
    /// The file the topology was taken from (the still's), for messages.
    pub reference: std::path::PathBuf,
    /// Its vertex count, triangles (OBJ order, before a mirroring transform swaps corners) and shading-normal
    /// topology: every file must have the same.
    pub vertices: usize,
    /// See `vertices`.
    pub indices: Vec<[u32; 3]>,
    /// See `vertices`.
    pub normal_indices: Vec<[u32; 3]>,
    /// See `vertices`.
    pub normals: usize,
}

impl MeshSequence {
    /// The file of frame `frame` (clamped to `first..=last`).
    pub fn file(&self, frame: u32) -> std::path::PathBuf {
        frame_path(&self.pattern, frame.clamp(self.first, self.last)).unwrap_or_else(|| self.pattern.clone())
    }

    /// The vertices and shading normals of `file`, placed, after checking that it has the sequence's topology.
    ///
    /// # Errors
    /// The OBJ's own errors, or one naming `file` when its vertex, triangle or normal counts or its faces differ
    /// from the reference file's.
    pub fn load(&self, file: &std::path::Path) -> crate::Result<(Vec<Vec3>, Vec<Vec3>)> {
        let mut obj = super::obj::load_obj(file)?;
        if !self.smooth {
            obj.geometry.flatten();
        }
        let g = obj.geometry;
        let reference = self.reference.display();
        if g.positions.len() != self.vertices || g.indices.len() != self.indices.len() {
            return Err(crate::Error::invalid(
                file,
                format!(
                    "{} vertices and {} triangles, but {reference} has {} and {}: the meshes of a sequence (or a mesh and its shutter_close) need the same topology",
                    g.positions.len(),
                    g.indices.len(),
                    self.vertices,
                    self.indices.len()
                ),
            ));
        }
        if g.indices != self.indices {
            let t = g.indices.iter().zip(&self.indices).position(|(a, b)| a != b).unwrap_or(0);
            return Err(crate::Error::invalid(
                file,
                format!("triangle {t} has other corners than in {reference}: the meshes of a sequence or a shutter_close need the same faces"),
            ));
        }
        if g.normals.len() != self.normals || g.normal_indices != self.normal_indices {
            return Err(crate::Error::invalid(
                file,
                format!("its vertex normals (vn) differ in number or use from {reference}'s: the meshes of a sequence or a shutter_close need the same"),
            ));
        }
        let (mut positions, mut normals) = (g.positions, g.normals);
        self.placement.place(&mut positions, &mut normals);
        if positions.iter().any(|p| !p.is_finite()) {
            return Err(crate::Error::invalid(file, "its vertices overflow to infinity once transformed"));
        }
        Ok((positions, normals))
    }
}

/// The vertices and normals of every mesh-sequence file some frames read, loaded and checked before the first
/// frame renders ([`Animation::load_sequences`]).
#[derive(Clone, Debug, Default)]
pub struct Deformations {
    frames: std::collections::HashMap<(usize, std::path::PathBuf), (Vec<Vec3>, Vec<Vec3>)>,
}

/// `pattern` with its last run of `#` replaced by `frame`, zero-padded to the run's length (wider when the number
/// needs it); `None` when there is no `#`.
pub fn frame_path(pattern: &std::path::Path, frame: u32) -> Option<std::path::PathBuf> {
    let name = pattern.file_name()?.to_str()?;
    let end = name.rfind('#')? + 1;
    let start = name[..end].rfind(|c| c != '#').map_or(0, |i| i + 1);
    let number = format!("{frame:0width$}", width = end - start);
    Some(pattern.with_file_name(format!("{}{number}{}", &name[..start], &name[end..])))
}

/// Everything of a scene file that changes with time, beside the scene it poses: see the module notes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Animation {
    /// The keyed camera, if any.
    pub camera: Option<CameraPath>,
    /// The shutter of every frame.
    pub shutter: Shutter,
    /// The frame range the file declares (`[animation] frames`, both ends included), if any.
    pub frames: Option<(u32, u32)>,
    /// The geometry entries that move.
    pub entries: Vec<EntryMotion>,
}

impl Animation {
    /// True when nothing moves: the scene is a still whatever the frame.
    pub fn is_still(&self) -> bool {
        self.camera.is_none() && self.entries.is_empty()
    }

    /// True when some geometry moves (rigidly or by a mesh sequence).
    pub fn geometry_moves(&self) -> bool {
        !self.entries.is_empty()
    }

    /// The frames whose mesh-sequence files frames `frames` read: each frame's own and, with the shutter open,
    /// those around every time of its shutter.
    fn frames_read(&self, frames: std::ops::Range<u32>) -> Vec<u32> {
        let mut out = Vec::new();
        for f in frames {
            let (open, close) = (f as f32 + self.shutter.open, f as f32 + self.shutter.close);
            let reach =
                if close > open { open.floor().max(0.0) as u32..=close.floor().max(0.0) as u32 + 1 } else { f..=f };
            for g in std::iter::once(f).chain(reach) {
                if !out.contains(&g) {
                    out.push(g);
                }
            }
        }
        out
    }

    /// The mesh-sequence files frames `frames` read, in frame order, each once.
    pub fn sequence_files(&self, frames: std::ops::Range<u32>) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for e in &self.entries {
            if let Some(s) = &e.sequence {
                for f in self.frames_read(frames.clone()) {
                    let file = s.file(f);
                    if !out.contains(&file) {
                        out.push(file);
                    }
                }
            }
        }
        out
    }

    /// Reads and checks every mesh-sequence file that frames `frames` use: a typo or a file of another topology
    /// is found before the first frame renders, not after hours of them.
    ///
    /// # Errors
    /// The first file that is missing, malformed or of another topology, by name.
    pub fn load_sequences(&self, frames: std::ops::Range<u32>) -> crate::Result<Deformations> {
        let mut out = Deformations::default();
        for (k, e) in self.entries.iter().enumerate() {
            let Some(s) = &e.sequence else { continue };
            for f in self.frames_read(frames.clone()) {
                let file = s.file(f);
                if !out.frames.contains_key(&(k, file.clone())) {
                    let loaded = s.load(&file)?;
                    out.frames.insert((k, file), loaded);
                }
            }
        }
        Ok(out)
    }

    /// Poses `scene` (loaded from the same file) for frame `frame`: the camera at the frame's time with its motion
    /// over the shutter, the sampler keyed by the frame, moving geometry at the frame's time and, when it moves
    /// while the shutter is open, at the shutter's keys ([`Scene::shutter_geometry`]); mesh sequences from
    /// `deformations` (which [`Animation::load_sequences`] filled for this frame). Returns true when the geometry
    /// changed, which is when the BVH must follow.
    pub fn pose(&self, scene: &mut Scene, frame: u32, deformations: &Deformations) -> bool {
        let t = frame as f32;
        scene.frame = Some(frame);
        if let Some(path) = &self.camera {
            scene.camera = path.camera_at(t, &scene.camera);
            scene.camera_motion =
                Some(CameraMotion { path: path.clone(), open: t + self.shutter.open, close: t + self.shutter.close });
        }
        let mut changed = false;
        for (k, e) in self.entries.iter().enumerate() {
            let (positions, normals) = self.entry_at(k, e, t, frame, deformations);
            let g = &mut scene.geometry;
            if g.positions[e.positions.clone()] != positions[..] || g.normals[e.normals.clone()] != normals[..] {
                g.positions[e.positions.clone()].copy_from_slice(&positions);
                g.normals[e.normals.clone()].copy_from_slice(&normals);
                changed = true;
            }
        }
        let shutter = self.shutter_geometry(scene, frame, deformations);
        if shutter != scene.shutter_geometry {
            scene.shutter_geometry = shutter;
            changed = true;
        }
        changed
    }

    /// The geometry of `scene` (posed at `frame`) at the keys of the frame's shutter, or `None` when the shutter
    /// is closed or nothing moves while it is open.
    fn shutter_geometry(&self, scene: &Scene, frame: u32, deformations: &Deformations) -> Option<ShutterGeometry> {
        let (open, close) = (frame as f32 + self.shutter.open, frame as f32 + self.shutter.close);
        if close <= open || self.entries.is_empty() {
            return None;
        }
        let times = ShutterTimes { open, close, segments: self.shutter.segments.max(1) };
        let (mut positions, mut normals) = (Vec::new(), Vec::new());
        for key in 0..=times.segments {
            let (mut p, mut n) = (scene.geometry.positions.clone(), scene.geometry.normals.clone());
            for (k, e) in self.entries.iter().enumerate() {
                let (ep, en) = self.entry_at(k, e, times.key_time(key), frame, deformations);
                p[e.positions.clone()].copy_from_slice(&ep);
                n[e.normals.clone()].copy_from_slice(&en);
            }
            positions.push(p);
            normals.push(n);
        }
        positions[1..].iter().any(|p| *p != positions[0]).then_some(ShutterGeometry { times, positions, normals })
    }

    /// Entry `k`'s vertices and normals at time `time` of frame `frame`: its mesh sequence between the files of the
    /// frames around `time` (or its rest pose, or its rest pose moving to its shutter-close vertices over the
    /// frame's shutter), then its keyed transform at `time`.
    fn entry_at(
        &self,
        k: usize,
        e: &EntryMotion,
        time: f32,
        frame: u32,
        deformations: &Deformations,
    ) -> (Vec<Vec3>, Vec<Vec3>) {
        let file = |f: u32| e.sequence.as_ref().and_then(|s| deformations.frames.get(&(k, s.file(f))));
        let (mut positions, mut normals) = if e.sequence.is_some() {
            let at = time.max(0.0);
            let before = at.floor() as u32;
            let s = at - before as f32;
            let a = file(before).unwrap_or(&e.rest);
            match file(before + 1).filter(|_| s > 0.0) {
                Some(b) => blend(a, b, s),
                None => a.clone(),
            }
        } else if let Some(close) = &e.close {
            let (open, shut) = (frame as f32 + self.shutter.open, frame as f32 + self.shutter.close);
            let s = if shut > open { ((time - open) / (shut - open)).clamp(0.0, 1.0) } else { 0.0 };
            blend(&e.rest, close, s)
        } else {
            e.rest.clone()
        };
        if let Some(transform) = &e.transform {
            let (matrix, rotation, scale) = transform.at(time);
            // An identity key leaves the entry exactly as it is (a quaternion turn by zero rounds the normals).
            let placement = Placement { matrix, rotation, scale };
            placement.place(&mut positions, &mut normals);
        }
        (positions, normals)
    }
}

/// Vertices and normals `s` of the way from `a` to `b` (normals renormalised), exactly `a` at 0.
fn blend(a: &(Vec<Vec3>, Vec<Vec3>), b: &(Vec<Vec3>, Vec<Vec3>), s: f32) -> (Vec<Vec3>, Vec<Vec3>) {
    if s == 0.0 {
        return a.clone();
    }
    let positions = a.0.iter().zip(&b.0).map(|(&p, &q)| lerp(p, q, s)).collect();
    let normals = a.1.iter().zip(&b.1).map(|(&n, &m)| lerp(n, m, s).normalize_or_zero()).collect();
    (positions, normals)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(time: f32, eye: Vec3) -> CameraKey {
        CameraKey { time, eye, look_at: Vec3::new(0.0, 0.0, -10.0), up: Vec3::Y, fov_y: 40.0 }
    }

    #[test]
    fn the_path_passes_through_its_keys_and_holds_outside_them() {
        let keys = vec![key(1.0, Vec3::ZERO), key(5.0, Vec3::X), key(9.0, Vec3::new(1.0, 2.0, 0.0))];
        let path = CameraPath::new(keys.clone(), true).unwrap();
        let base =
            Camera { eye: Vec3::ZERO, look_at: Vec3::Z, up: Vec3::Y, fov_y: 45.0, aperture: 0.0, focus_distance: 1.0 };
        for k in &keys {
            assert_eq!(path.camera_at(k.time, &base).eye, k.eye);
        }
        assert_eq!(path.camera_at(-3.0, &base).eye, Vec3::ZERO);
        assert_eq!(path.camera_at(100.0, &base).eye, Vec3::new(1.0, 2.0, 0.0));
        // Two keys: a straight line at constant speed.
        let line = CameraPath::new(keys[..2].to_vec(), true).unwrap();
        let mid = line.camera_at(3.0, &base).eye;
        assert!((mid - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6, "{mid}");
        let quarter = line.camera_at(2.0, &base).eye;
        assert!((quarter - Vec3::new(0.25, 0.0, 0.0)).length() < 1e-6, "{quarter}");
        // Focus follows look_at.
        assert_eq!(path.camera_at(1.0, &base).focus_distance, 10.0);
    }

    #[test]
    fn a_path_moves_only_where_its_keys_differ() {
        let (a, b) = (Vec3::ZERO, Vec3::X);
        let path = CameraPath::new(vec![key(0.0, a), key(1.0, a), key(2.0, a), key(3.0, b)], true).unwrap();
        assert!(!path.moves_between(-5.0, 0.5));
        // Segment 1 has key 3 as a neighbour through its tangent at key 2.
        assert!(path.moves_between(1.2, 1.4));
        assert!(path.moves_between(2.5, 2.6));
        assert!(!path.moves_between(4.0, 9.0));
        let base = Camera { eye: a, look_at: Vec3::Z, up: Vec3::Y, fov_y: 45.0, aperture: 0.0, focus_distance: 1.0 };
        // A still stretch is exactly still: no rounding.
        assert_eq!(path.camera_at(0.3, &base).eye, a);
    }

    #[test]
    fn bad_paths_are_refused() {
        assert!(CameraPath::new(vec![key(0.0, Vec3::ZERO)], true).unwrap_err().contains("at least 2 keys"));
        let e = CameraPath::new(vec![key(1.0, Vec3::ZERO), key(1.0, Vec3::X)], true).unwrap_err();
        assert_eq!(e, "key times must increase: 1 follows 1");
        // Up turns through the view direction between two fine keys.
        let mut k1 = key(0.0, Vec3::ZERO);
        k1.up = Vec3::new(0.0, 1.0, 1.0);
        let mut k2 = key(1.0, Vec3::ZERO);
        k2.up = Vec3::new(0.0, -1.0, 1.0);
        let path = CameraPath::new(vec![k1, k2], true).unwrap();
        assert_eq!(path.first_degenerate(64).map(|(i, _)| i), Some(0));
    }

    #[test]
    fn frame_paths_replace_the_last_run_of_hashes() {
        let p = |s: &str, f| frame_path(std::path::Path::new(s), f).map(|p| p.display().to_string());
        assert_eq!(p("out/wave.####.obj", 7).as_deref(), Some("out/wave.0007.obj"));
        assert_eq!(p("a#b.#.exr", 12345).as_deref(), Some("a#b.12345.exr"));
        assert_eq!(p("no-hash.exr", 1), None);
    }
}
