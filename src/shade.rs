//! Stage 3, shade: what each hit does with its ray — the radiance it sees (background, emitters), the weights of
//! its shadow rays towards every light sample, and the directions and weights of its reflection and refraction
//! children — for a batch at a time.
//!
//! Hits are grouped by material and each group is shaded by one loop specialised to its material, so the material
//! enum is matched once per group, not once per ray. Every ray's result depends only on that ray and its hit (and
//! the keyed samples of [`crate::rng`]), never on which other rays share its batch.
//!
//! Shading runs in three steps, each writing one *slot* of per-ray results into [`Shaded`] for the spawn stage to
//! turn into rays: [`shade`] (the hit frames, the background and emission, once per batch), [`shade_light`] (one
//! light sample of one light) and [`scatter`] (one child slot). The render loop runs the last two once per light
//! sample and child slot the render plan has, so the storage is one slot per ray however much the tree branches.
//!
//! Two normals meet at a hit. The *geometric* normal is the triangle's; it decides which side of the surface a
//! child ray starts on (spawn offsets along it) and so which side it really travels. The *shading* normal is
//! interpolated from the corners' normals where the triangle has them ([`crate::scene::Geometry::normal_indices`])
//! and gives the directions and the lighting. Where they disagree, these rules keep every child on its geometric
//! side (`docs/scene-format.md`, "Shading normals"):
//!
//! - the shading normal is turned into the hemisphere of the geometric one facing the ray; if the ray still comes
//!   from behind its tangent plane (near a silhouette), the hit is shaded with the geometric normal;
//! - a reflected direction below the geometric surface, or a refracted one above it, is mirrored across the
//!   triangle's plane ([`keep_side`]), which is continuous where the two agree and changes no weight; a *sampled*
//!   direction on the wrong side (glossy, rough glass) is dropped instead, as the horizon clips the lobe;
//! - a light lights the hit only if it is in front of both normals: in front of the shading normal for the cosine,
//!   and of the geometric one because the shadow ray leaves on that side;
//! - whether a refraction enters or leaves a medium is read off the medium stack, never off either normal.
//!
//! Glossy lobes are estimated twice, by light samples and by glossy children that hit emitters; the two are
//! combined by the balance heuristic (Veach 1997) with their sample counts, `N p_light / (N p_light + M p_lobe)`
//! for a light sample and the complement for a child, so every emitter's glossy reflection is counted once.

use std::f32::consts::PI;

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use glam::Vec3;

use crate::bsdf;
use crate::film::TileFilm;
use crate::light::{AreaEmitter, LightSource, Lights};
use crate::ray::Hit;
use crate::rng::{Dimension, Sampler};
use crate::scene::{Dielectric, Glossy, Material, Mirror, Phong, Scene};
use crate::spawn::offset_origin_scaled;
use crate::stream::{HitStream, MediumStack, RayStream, RayType};
use crate::{Error, Result};

/// What shading needs of a scene, laid out for lookups by triangle.
pub struct ShadingScene {
    /// Per triangle, its front normal and its extent, side by side so that a hit reads them from one line.
    pub fronts: Vec<Front>,
    /// Unit shading normals of each triangle's corners, `[Vec3::ZERO; 3]` for a flat triangle; empty when no
    /// triangle has any.
    pub shading_normals: Vec<[Vec3; 3]>,
    /// The corners of each triangle.
    pub corners: Vec<[Vec3; 3]>,
    /// Material index per triangle.
    pub material_of: Vec<u32>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Emitted radiance per material (a table, so emission costs no match per ray).
    pub emission_of: Vec<Vec3>,
    /// Per material: whether its shading reads the hit's mirror direction ([`Shaded::mirror`]), which [`shade`]
    /// then computes once per hit for every light sample and child slot.
    pub uses_mirror: Vec<bool>,
    /// The lights, prepared for sampling.
    pub lights: Lights,
    /// Radiance of escaping rays.
    pub background: Vec3,
    /// Shadow rays per area light per lit hit.
    pub light_samples: u32,
    /// Children per glossy or rough-dielectric hit.
    pub glossy_samples: u32,
    /// The deepest bounce: hits there spawn no children, so their light samples take the whole lobe.
    pub max_depth: u32,
    /// The render's sampler ([`crate::rng::Sampler`]).
    pub sampler: Sampler,
    /// Samples per pixel of the whole render: with a kind's branching, how many values a sampler key draws.
    pub spp: u32,
    /// The triangles that move over the open shutter, shaded at each ray's time; `None` when nothing does.
    pub moving: Option<MovingShading>,
}

/// A static triangle's front and scale, precomputed once per scene instead of once per hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Front {
    /// Unit geometric normal (zero for degenerate triangles, which are never hit), unflipped: the front side, from
    /// which emitters emit.
    pub normal: Vec3,
    /// Largest coordinate magnitude of the corners ([`extent`]).
    pub extent: f32,
}

/// Largest coordinate magnitude of a triangle's corners: the scale of a hit position's rounding error, which
/// [`crate::spawn::offset_origin_scaled`] offsets by.
#[inline]
fn extent(corners: &[Vec3; 3]) -> f32 {
    corners[0].abs().max(corners[1].abs()).max(corners[2].abs()).max_element()
}

/// What shading needs of the triangles that move over an open shutter: their corners and shading normals at the
/// shutter's keys, interpolated at each ray's time as the traversal interpolates them
/// ([`crate::bvh::motion::ShutterTimes::place`], [`crate::bvh::motion::lerp`]).
pub struct MovingShading {
    /// The shutter and its keys.
    pub times: crate::bvh::ShutterTimes,
    /// Per triangle of the scene, its slot among the moving ones, or `u32::MAX` for a static triangle.
    pub slot: Vec<u32>,
    /// Per key, per moving triangle: its corners.
    pub corners: Vec<Vec<[Vec3; 3]>>,
    /// Per key, per moving triangle: its corners' shading normals (`[Vec3::ZERO; 3]` when flat).
    pub normals: Vec<Vec<[Vec3; 3]>>,
}

impl MovingShading {
    /// The moving triangles of `scene`'s shutter geometry, if some triangle moves over it.
    fn new(scene: &Scene) -> Option<MovingShading> {
        let sg = scene.shutter_geometry.as_ref()?;
        let g = &scene.geometry;
        let moving = sg.moving_triangles(g);
        if moving.is_empty() {
            return None;
        }
        let mut slot = vec![u32::MAX; g.len()];
        for (k, &t) in moving.iter().enumerate() {
            slot[t as usize] = k as u32;
        }
        let corners = (0..sg.positions.len())
            .map(|key| {
                let p = &sg.positions[key];
                moving.iter().map(|&t| g.indices[t as usize].map(|v| p[v as usize])).collect()
            })
            .collect();
        let normals = (0..sg.normals.len())
            .map(|key| {
                let n = &sg.normals[key];
                moving
                    .iter()
                    .map(|&t| match g.normal_indices.get(t as usize) {
                        Some(&k) if k != crate::scene::Geometry::FLAT && g.shading_normals(t as usize).is_some() => {
                            k.map(|v| n.get(v as usize).map_or(Vec3::ZERO, |m| m.normalize_or_zero()))
                        }
                        _ => [Vec3::ZERO; 3],
                    })
                    .collect()
            })
            .collect();
        Some(MovingShading { times: sg.times, slot, corners, normals })
    }

    /// Moving triangle `k`'s corners and corner shading normals at time `t` (the normals zero when it is flat).
    #[inline]
    fn at(&self, k: usize, t: f32) -> ([Vec3; 3], [Vec3; 3]) {
        use crate::bvh::motion::lerp_corners;
        let (key, s) = self.times.place(t);
        let corners = lerp_corners(&self.corners[key][k], &self.corners[key + 1][k], s);
        let (na, nb) = (&self.normals[key][k], &self.normals[key + 1][k]);
        let normals = if na[0] == Vec3::ZERO || nb[0] == Vec3::ZERO {
            [Vec3::ZERO; 3]
        } else {
            lerp_corners(na, nb, s).map(|n| n.normalize_or_zero())
        };
        (corners, normals)
    }
}

impl ShadingScene {
    /// Precomputes normals, flattens materials and prepares the lights.
    ///
    /// # Errors
    /// [`Error::Setting`] for an area light that cannot be sampled ([`Lights::new`]).
    pub fn new(scene: &Scene) -> Result<Self> {
        let g = &scene.geometry;
        let (fronts, corners) = (0..g.len())
            .map(|i| {
                let [a, b, c] = g.triangle(i);
                let normal = (b - a).cross(c - a).normalize_or_zero();
                (Front { normal, extent: extent(&[a, b, c]) }, [a, b, c])
            })
            .unzip();
        let shading_normals = if g.has_shading_normals() {
            (0..g.len()).map(|i| g.shading_normals(i).unwrap_or([Vec3::ZERO; 3])).collect()
        } else {
            Vec::new()
        };
        let materials: Vec<Material> = scene.materials.iter().map(|m| m.material.clone()).collect();
        let lights = Lights::new(scene)?;
        if lights.len() > u16::MAX as usize {
            return Err(Error::Setting(format!("{} lights: at most {} are supported", lights.len(), u16::MAX)));
        }
        Ok(ShadingScene {
            fronts,
            shading_normals,
            corners,
            material_of: g.material_of.clone(),
            emission_of: materials.iter().map(Material::emission).collect(),
            uses_mirror: materials.iter().map(uses_mirror).collect(),
            materials,
            lights,
            background: scene.background,
            light_samples: scene.tree.light_samples,
            glossy_samples: scene.tree.glossy_samples,
            max_depth: scene.tree.max_depth,
            sampler: Sampler::new(scene.image.sampler, scene.image.width),
            spp: scene.image.spp,
            moving: MovingShading::new(scene),
        })
    }

    /// Triangle `prim` as a ray at time `time` meets it: its unit front normal and extent, its corners and its
    /// corners' shading normals (zero when flat, `None` when the scene has none). Static triangles are the same
    /// at every time; moving ones are interpolated at `time`.
    #[inline]
    fn triangle_at(&self, prim: usize, time: f32) -> (Front, [Vec3; 3], Option<[Vec3; 3]>) {
        if let Some(m) = &self.moving {
            let k = m.slot[prim];
            if k != u32::MAX {
                let (corners, normals) = m.at(k as usize, time);
                let [a, b, c] = corners;
                let front = Front { normal: (b - a).cross(c - a).normalize_or_zero(), extent: extent(&corners) };
                return (front, corners, Some(normals));
            }
        }
        (self.fronts[prim], self.corners[prim], self.shading_normals.get(prim).copied())
    }

    fn ior_of(&self, medium: Option<u32>) -> f32 {
        match medium.map(|m| &self.materials[m as usize]) {
            Some(Material::Dielectric(d)) => d.ior,
            _ => 1.0,
        }
    }

    /// Shadow rays light `l` gets per lit hit: one for a point light, `light_samples` for an area light.
    pub fn samples_of(&self, l: usize) -> u32 {
        match self.lights.sources[l] {
            LightSource::Point(_) => 1,
            LightSource::Area(_) => self.light_samples,
        }
    }

    /// The glossy children a hit at `depth` sends: none at the deepest bounce, which the light samples' share of
    /// multiple importance sampling must know.
    #[inline]
    fn children_at(&self, depth: u32) -> u32 {
        if depth < self.max_depth {
            self.glossy_samples
        } else {
            0
        }
    }
}

/// Whether shading `m` reads the mirror direction: a highlight towards the lights (Phong, Glossy), a mirror child
/// (Whitted's `kr`, mirrors, smooth glass) or a lobe about it (Glossy). Rough glass samples about the normal.
fn uses_mirror(m: &Material) -> bool {
    match m {
        Material::Phong(p) => p.ks != Vec3::ZERO || p.kr != Vec3::ZERO,
        Material::Glossy(g) => g.ks != Vec3::ZERO,
        Material::Mirror(_) => true,
        Material::Dielectric(d) => !d.is_rough(),
    }
}

/// Marks a ray that hit nothing in [`Shaded::material`].
pub const NO_MATERIAL: u32 = u32::MAX;

/// Declares [`Shaded`]'s columns once, with the value each is reset to: the struct (columns private to this
/// module, so only shading writes them and every reset keeps their lengths equal), its allocation, and a slice
/// accessor per column for the spawn stage.
macro_rules! shaded_columns {
    ($( $(#[$meta:meta])* $name:ident: $ty:ty = $default:expr, )*) => {
        /// Per-ray results of shading a batch, in the worker's arena: the hit's frame, and the current light-sample
        /// and child slots. Weights are final throughputs: zero means "spawn nothing".
        pub struct Shaded<'a> {
            $( $name: BVec<'a, $ty>, )*
        }

        impl<'a> Shaded<'a> {
            /// Empty results with room for `capacity` rays.
            pub fn with_capacity_in(capacity: usize, arena: &'a Bump) -> Self {
                Shaded { $( $name: BVec::with_capacity_in(capacity, arena), )* }
            }

            /// Every column cleared and filled with its reset value for `n` rays.
            fn reset(&mut self, n: usize) {
                $( self.$name.clear(); self.$name.resize(n, $default); )*
            }

            $(
                $(#[$meta])*
                #[inline]
                pub fn $name(&self) -> &[$ty] {
                    &self.$name
                }
            )*
        }
    };
}

shaded_columns! {
    /// Material of the hit, [`NO_MATERIAL`] on a miss.
    material: u32 = NO_MATERIAL,
    /// Hit position.
    position: Vec3 = Vec3::ZERO,
    /// Unit geometric normal, turned to face the incoming ray: the side children are offset to.
    normal: Vec3 = Vec3::ZERO,
    /// Unit shading normal, in the hemisphere of [`Shaded::normal`] and facing the incoming ray; equal to it on
    /// flat triangles and where the ray comes from behind the interpolated normal.
    shading_normal: Vec3 = Vec3::ZERO,
    /// Largest coordinate magnitude of the hit triangle's corners: the scale of the hit position's rounding
    /// error, which [`crate::spawn::offset_origin_scaled`] offsets by.
    extent: f32 = 0.0,
    /// The ray's unit direction.
    incoming: Vec3 = Vec3::ZERO,
    /// The mirror direction of [`Shaded::incoming`] about the shading normal, kept on the geometric side
    /// ([`keep_side`]); filled only for materials that read it ([`ShadingScene::new`]'s `uses_mirror`): the
    /// highlight of every light sample and the mirror children share one.
    mirror: Vec3 = Vec3::ZERO,
    /// Light slot: the unoccluded contribution of the current light sample (zero: no shadow ray).
    light_weight: Vec3 = Vec3::ZERO,
    /// Light slot: the point the shadow ray goes to (the light, or the sampled light point moved off its surface).
    light_target: Vec3 = Vec3::ZERO,
    /// Child slot: direction of the reflection ray.
    reflect_dir: Vec3 = Vec3::ZERO,
    /// Child slot: throughput of the reflection ray (zero: none).
    reflect_weight: Vec3 = Vec3::ZERO,
    /// Child slot: [`RayType::Reflection`] or [`RayType::GlossyReflection`].
    reflect_kind: RayType = RayType::Reflection,
    /// Child slot: the reflection's lobe density for multiple importance sampling (0: none).
    reflect_pdf: f32 = 0.0,
    /// Child slot: direction of the refracted ray.
    refract_dir: Vec3 = Vec3::ZERO,
    /// Child slot: throughput of the refracted ray (zero: none).
    refract_weight: Vec3 = Vec3::ZERO,
    /// Child slot: [`RayType::Refraction`] or [`RayType::GlossyRefraction`].
    refract_kind: RayType = RayType::Refraction,
    /// Child slot: the media the refracted ray travels in.
    refract_medium: MediumStack = MediumStack::VACUUM,
}

impl Shaded<'_> {
    /// Number of rays shaded.
    pub fn len(&self) -> usize {
        self.material.len()
    }

    /// True when nothing was shaded.
    pub fn is_empty(&self) -> bool {
        self.material.is_empty()
    }

    fn clear_light_slot(&mut self) {
        self.light_weight.iter_mut().for_each(|w| *w = Vec3::ZERO);
    }

    fn clear_child_slot(&mut self) {
        self.reflect_weight.iter_mut().for_each(|w| *w = Vec3::ZERO);
        self.refract_weight.iter_mut().for_each(|w| *w = Vec3::ZERO);
    }
}

/// Scratch for grouping a batch's hits by material: ray indices sorted by material, and each group's end.
pub struct MaterialGroups<'a> {
    order: BVec<'a, u32>,
    ends: BVec<'a, u32>,
}

impl<'a> MaterialGroups<'a> {
    /// Room for `capacity` rays over `materials` materials.
    pub fn with_capacity_in(capacity: usize, materials: usize, arena: &'a Bump) -> Self {
        MaterialGroups {
            order: BVec::with_capacity_in(capacity, arena),
            ends: BVec::with_capacity_in(materials + 1, arena),
        }
    }

    /// Counting sort of the hit rays by material. Stable, so rays keep spawn order within a group.
    fn sort(&mut self, materials: usize, material: &[u32]) {
        self.ends.clear();
        self.ends.resize(materials + 1, 0);
        for &m in material.iter().filter(|&&m| m != NO_MATERIAL) {
            self.ends[m as usize + 1] += 1;
        }
        for m in 1..=materials {
            self.ends[m] += self.ends[m - 1];
        }
        self.order.clear();
        self.order.resize(self.ends[materials] as usize, 0);
        for (i, &m) in material.iter().enumerate().filter(|(_, &m)| m != NO_MATERIAL) {
            let slot = &mut self.ends[m as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
        // Each entry now holds its group's end, which is where the next group starts.
    }

    /// The rays of material `m`, valid after [`MaterialGroups::sort`].
    fn group(&self, m: usize) -> &[u32] {
        let start = if m == 0 { 0 } else { self.ends[m - 1] as usize };
        &self.order[start..self.ends[m] as usize]
    }
}

/// Shades a traced batch: escaping rays add the background to the film, rays meeting the front of an emitter add
/// its emission (weighted for multiple importance sampling when the ray was a glossy sample), and every hit gets
/// its frame in `out`; the hits are grouped by material for [`shade_light`] and [`scatter`].
pub fn shade(
    scene: &ShadingScene,
    rays: &RayStream<'_>,
    hits: &HitStream<'_>,
    film: &mut TileFilm<'_>,
    groups: &mut MaterialGroups<'_>,
    out: &mut Shaded<'_>,
) {
    let n = rays.len();
    out.reset(n);
    // Every column cut to the batch's length once: with one length for all of them the compiler drops their
    // bounds checks in the loop below.
    let (ox, oy, oz) = (&rays.ox()[..n], &rays.oy()[..n], &rays.oz()[..n]);
    let (dx, dy, dz) = (&rays.dx()[..n], &rays.dy()[..n], &rays.dz()[..n]);
    let (time, lobe_pdf) = (&rays.time()[..n], &rays.lobe_pdf()[..n]);
    let (hit_t, hit_prim) = (&hits.t[..n], &hits.prim[..n]);
    let material = &mut out.material[..n];
    let (position, extent) = (&mut out.position[..n], &mut out.extent[..n]);
    let (normal, shading_normal) = (&mut out.normal[..n], &mut out.shading_normal[..n]);
    let (incoming, mirror) = (&mut out.incoming[..n], &mut out.mirror[..n]);
    for i in 0..n {
        let prim = hit_prim[i];
        if prim == Hit::MISS {
            if scene.background != Vec3::ZERO {
                film.add_ray(rays, i, scene.background);
            }
            continue;
        }
        let d = Vec3::new(dx[i], dy[i], dz[i]);
        let (Front { normal: front, extent: scale }, corners, shading_normals) =
            scene.triangle_at(prim as usize, time[i]);
        let m = scene.material_of[prim as usize];
        material[i] = m;
        let p = Vec3::new(ox[i], oy[i], oz[i]) + hit_t[i] * d;
        let (on, [v, w]) = on_triangle(p, &corners);
        position[i] = on;
        extent[i] = scale;
        let unit = d.normalize();
        incoming[i] = unit;
        let n_geo = if front.dot(d) > 0.0 { -front } else { front };
        normal[i] = n_geo;
        let n_shading = match shading_normals.and_then(|n| interpolate_normal(&n, v, w)) {
            Some(n) => {
                let n = if n.dot(n_geo) < 0.0 { -n } else { n };
                // Seen from behind its own tangent plane the shading normal would reflect into the surface and
                // refract out of it; the geometric normal is the only consistent one there.
                if n.dot(d) < 0.0 {
                    n
                } else {
                    n_geo
                }
            }
            None => n_geo,
        };
        shading_normal[i] = n_shading;
        if scene.uses_mirror[m as usize] {
            mirror[i] = keep_side(reflect(unit, n_shading), n_geo);
        }
        let emission = scene.emission_of[m as usize];
        if emission != Vec3::ZERO && front.dot(d) < 0.0 {
            let lobe_pdf = lobe_pdf[i];
            let weight = if lobe_pdf > 0.0 {
                lobe_share(scene, m, (prim, time[i]), lobe_pdf, hit_t[i] * d.length(), -front.dot(unit))
            } else {
                1.0
            };
            film.add_ray(rays, i, emission * weight);
        }
    }
    groups.sort(scene.materials.len(), &out.material);
}

/// The unit shading normal at barycentric coordinates `(v, w)` of corner normals `[a, b, c]`, or `None` for a flat
/// triangle (zero normals) or interpolated normals that cancel.
#[inline]
fn interpolate_normal([a, b, c]: &[Vec3; 3], v: f32, w: f32) -> Option<Vec3> {
    if *a == Vec3::ZERO {
        return None;
    }
    let n = ((1.0 - v - w) * *a + v * *b + w * *c).normalize_or_zero();
    (n != Vec3::ZERO).then_some(n)
}

/// The balance-heuristic weight of a glossy child that met emitter material `m` at `distance` (on triangle `at.0`
/// at time `at.1`), its direction at cosine `cos_light` to the emitter's normal, when its lobe sampled it with
/// `lobe_pdf` (times its children).
#[inline]
fn lobe_share(scene: &ShadingScene, m: u32, at: (u32, f32), lobe_pdf: f32, distance: f32, cos_light: f32) -> f32 {
    let l = scene.lights.emitter_of[m as usize];
    match scene.lights.sources.get(l as usize) {
        Some(LightSource::Area(e)) => {
            let area = e.area_at(at.0, at.1);
            let light_pdf = scene.light_samples as f32 * AreaEmitter::pdf_solid_angle(area, distance, cos_light);
            lobe_pdf / (lobe_pdf + light_pdf)
        }
        // An emitter that is not a light is found by no light sample: the child's estimate is the only one.
        _ => 1.0,
    }
}

/// Fills the light slot of `out` for sample `j` of light `l` at every hit of a material that takes direct light:
/// the contribution its shadow ray carries if unoccluded, and where the ray goes. Hits that the sample cannot
/// light (behind the surface or the emitter) get none.
pub fn shade_light(
    scene: &ShadingScene,
    l: usize,
    j: u32,
    depth: u32,
    rays: &RayStream<'_>,
    groups: &MaterialGroups<'_>,
    out: &mut Shaded<'_>,
) {
    out.clear_light_slot();
    let light = &scene.lights.sources[l];
    for (m, material) in scene.materials.iter().enumerate() {
        let group = groups.group(m);
        if group.is_empty() {
            continue;
        }
        match (material, light) {
            (Material::Phong(p), LightSource::Point(point)) => {
                let f = PhongLobe::whitted(p);
                light_point_light(&f, point, group, rays, out);
            }
            (Material::Glossy(g), LightSource::Point(point)) => {
                let f = PhongLobe::glossy(g, 0);
                light_point_light(&f, point, group, rays, out);
            }
            (Material::Phong(p), LightSource::Area(e)) => {
                let f = PhongLobe::whitted(p);
                light_area_light(scene, &f, e, l, j, group, rays, out);
            }
            (Material::Glossy(g), LightSource::Area(e)) => {
                let f = PhongLobe::glossy(g, scene.children_at(depth));
                light_area_light(scene, &f, e, l, j, group, rays, out);
            }
            (Material::Mirror(_) | Material::Dielectric(_), _) => {}
        }
    }
}

/// Fills the child slot `k` of `out`: the reflection and refraction rays the hits send in that slot. Slot 0 is
/// the only one of mirrors, Whitted's `kr` and smooth glass; glossy materials and rough glass fill slots
/// `0..glossy_samples`, each from its own sample.
pub fn scatter(scene: &ShadingScene, k: u32, rays: &RayStream<'_>, groups: &MaterialGroups<'_>, out: &mut Shaded<'_>) {
    out.clear_child_slot();
    for (m, material) in scene.materials.iter().enumerate() {
        let group = groups.group(m);
        if group.is_empty() {
            continue;
        }
        match material {
            Material::Phong(p) if k == 0 && p.kr != Vec3::ZERO => scatter_whitted(p, group, rays, out),
            Material::Mirror(p) if k == 0 => scatter_mirror(p, group, rays, out),
            Material::Dielectric(d) if !d.is_rough() && k == 0 => {
                scatter_dielectric(scene, m as u32, d, group, rays, out)
            }
            Material::Dielectric(d) if d.is_rough() && k < scene.glossy_samples => {
                scatter_rough_dielectric(scene, m as u32, d, k, group, rays, out)
            }
            Material::Glossy(g) if k < scene.glossy_samples && g.ks != Vec3::ZERO => {
                scatter_glossy(scene, g, k, group, rays, out)
            }
            _ => {}
        }
    }
}

/// The point of the triangle nearest `p`, rebuilt from barycentric coordinates, and those coordinates `(v, w)`
/// (the weights of the second and third corners).
///
/// `o + t d` carries an error proportional to the ray's origin and length, which on a large scene exceeds the
/// spawn offset and causes shadow acne. A point rebuilt as a weighted sum of the corners has an error proportional
/// to the corners' own coordinates, which is what the ULP-based offset of [`crate::spawn::offset_origin_scaled`]
/// assumes.
#[inline]
fn on_triangle(p: Vec3, [a, b, c]: &[Vec3; 3]) -> (Vec3, [f32; 2]) {
    let (e0, e1, ep) = (*b - *a, *c - *a, p - *a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (ep.dot(e0), ep.dot(e1));
    let denom = d00 * d11 - d01 * d01;
    if denom.is_nan() || denom == 0.0 {
        return (p, [0.0; 2]);
    }
    let v = ((d11 * d20 - d01 * d21) / denom).clamp(0.0, 1.0);
    let w = ((d00 * d21 - d01 * d20) / denom).clamp(0.0, 1.0 - v);
    ((1.0 - v - w) * *a + v * *b + w * *c, [v, w])
}

/// Mirror direction of `d` about the unit normal `n`.
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// The unit direction `dir` on the side of the plane with unit normal `side` that `side` points to: unchanged if
/// it is there already, else mirrored across the plane. Where the mirrored direction still rounds into the plane
/// (`dir` within about 1e-7 of it), it is tilted off by a cosine of `1e-3`, so that it surely leaves the surface
/// on the side its origin was offset to.
///
/// With a shading normal, this is what keeps a reflected ray from going into the surface and a refracted one from
/// coming back out of it: the ray would hit its own triangle from the wrong side, or miss the surface it should
/// have crossed.
#[inline]
pub fn keep_side(dir: Vec3, side: Vec3) -> Vec3 {
    let c = dir.dot(side);
    if c > 0.0 {
        return dir;
    }
    let mirrored = dir - 2.0 * c * side;
    if mirrored.dot(side) > 0.0 {
        mirrored
    } else {
        (dir + (1e-3 - c) * side).normalize()
    }
}

/// The BRDF of a Phong or Glossy material towards lights: `kd / pi + ks (ns + 2) / (2 pi) cos^ns(alpha)`, and how
/// many glossy children share the lobe with the light samples (0 for Whitted's highlight, which no ray samples).
struct PhongLobe {
    diffuse: Vec3,
    specular: Vec3,
    has_specular: bool,
    ns: f32,
    children: u32,
}

impl PhongLobe {
    fn whitted(m: &Phong) -> PhongLobe {
        PhongLobe {
            diffuse: m.kd / PI,
            specular: m.ks * ((m.ns + 2.0) / (2.0 * PI)),
            has_specular: m.ks != Vec3::ZERO,
            ns: m.ns,
            children: 0,
        }
    }

    fn glossy(m: &Glossy, children: u32) -> PhongLobe {
        let has_specular = m.ks != Vec3::ZERO;
        PhongLobe {
            diffuse: m.kd / PI,
            specular: m.ks * ((m.ns + 2.0) / (2.0 * PI)),
            has_specular,
            ns: m.ns,
            children: if has_specular { children } else { 0 },
        }
    }
}

/// Lambertian plus normalised Phong towards a point light: `w f I cos / r^2`. Cosines are taken with the shading
/// normal; a light behind the geometric surface gives nothing (see the module notes).
fn light_point_light(
    f: &PhongLobe,
    light: &crate::scene::PointLight,
    group: &[u32],
    rays: &RayStream<'_>,
    out: &mut Shaded<'_>,
) {
    // One length for every column (see `shade`), so the compiler checks each ray's index once.
    let n = out.len();
    let (weight, position) = (&rays.weight()[..n], &out.position[..n]);
    let (shading_normal, normal, mirror) = (&out.shading_normal[..n], &out.normal[..n], &out.mirror[..n]);
    let (light_weight, light_target) = (&mut out.light_weight[..n], &mut out.light_target[..n]);
    for &i in group {
        let i = i as usize;
        let (w, p, n) = (weight[i], position[i], shading_normal[i]);
        let n_geo = normal[i];
        let to_light = light.position - p;
        let r2 = to_light.length_squared();
        let wi = to_light / r2.sqrt();
        let cos = n.dot(wi);
        if cos <= 0.0 || n_geo.dot(wi) <= 0.0 || !r2.is_normal() {
            continue;
        }
        let mut brdf = f.diffuse;
        if f.has_specular {
            brdf += f.specular * mirror[i].dot(wi).max(0.0).powf(f.ns);
        }
        light_weight[i] = w * brdf * light.intensity * (cos / r2);
        light_target[i] = light.position;
    }
}

/// Lambertian plus normalised Phong towards a point sampled on an area light, the lobe's part weighted by the
/// balance heuristic against the glossy children (module notes):
/// `w (f_d + f_s w_light) Le cos / (N pdf_omega)`.
#[allow(clippy::too_many_arguments)] // one call site per material kind; a struct would only rename the arguments
fn light_area_light(
    scene: &ShadingScene,
    f: &PhongLobe,
    e: &crate::light::AreaEmitter,
    l: usize,
    j: u32,
    group: &[u32],
    rays: &RayStream<'_>,
    out: &mut Shaded<'_>,
) {
    let samples = scene.light_samples;
    let count = scene.spp * samples;
    let (lights, children) = (samples as f32, f.children as f32);
    for &i in group {
        let i = i as usize;
        let index = rays.sample()[i].wrapping_mul(samples).wrapping_add(j);
        let (u, v) = scene.sampler.sample_2d(rays.pixel()[i], index, count, rays.key()[i], Dimension::Light(l as u32));
        let y = e.sample(u, v, rays.time()[i]);
        let (w, p, n) = (rays.weight()[i], out.position[i], out.shading_normal[i]);
        let n_geo = out.normal[i];
        let to_light = y.position - p;
        let r2 = to_light.length_squared();
        let distance = r2.sqrt();
        let wi = to_light / distance;
        let (cos, cos_light) = (n.dot(wi), -y.normal.dot(wi));
        if cos <= 0.0 || n_geo.dot(wi) <= 0.0 || cos_light <= 0.0 || !r2.is_normal() {
            continue;
        }
        let light_pdf = AreaEmitter::pdf_solid_angle(y.area, distance, cos_light);
        let mut brdf = f.diffuse;
        if f.has_specular {
            let cos_alpha = out.mirror[i].dot(wi);
            if cos_alpha > 0.0 {
                let lobe = f.specular * cos_alpha.powf(f.ns);
                let share = if f.children > 0 {
                    let lobe_pdf = children * bsdf::phong_lobe_pdf(f.ns, cos_alpha);
                    lights * light_pdf / (lights * light_pdf + lobe_pdf)
                } else {
                    1.0
                };
                brdf += lobe * share;
            }
        }
        out.light_weight[i] = w * brdf * e.radiance * (cos / (lights * light_pdf));
        // Moved off the emitter towards the receiver, so that the shadow ray cannot end on the emitter's own
        // triangle: the emitter is never its own occluder.
        out.light_target[i] = offset_origin_scaled(y.position, y.normal, y.extent);
    }
}

/// Whitted's mirror term of a Phong material.
fn scatter_whitted(m: &Phong, group: &[u32], rays: &RayStream<'_>, out: &mut Shaded<'_>) {
    for &i in group {
        let i = i as usize;
        out.reflect_dir[i] = out.mirror[i];
        out.reflect_weight[i] = rays.weight()[i] * m.kr;
        out.reflect_kind[i] = RayType::Reflection;
        out.reflect_pdf[i] = 0.0;
    }
}

fn scatter_mirror(m: &Mirror, group: &[u32], rays: &RayStream<'_>, out: &mut Shaded<'_>) {
    for &i in group {
        let i = i as usize;
        out.reflect_dir[i] = out.mirror[i];
        out.reflect_weight[i] = rays.weight()[i] * m.kr;
        out.reflect_kind[i] = RayType::Reflection;
        out.reflect_pdf[i] = 0.0;
    }
}

/// Child `k` of a glossy hit: a direction sampled from the lobe about the mirror direction, weighted
/// `ks (ns + 2) / (ns + 1) cos / M`; one below the surface is dropped.
fn scatter_glossy(scene: &ShadingScene, m: &Glossy, k: u32, group: &[u32], rays: &RayStream<'_>, out: &mut Shaded<'_>) {
    let children = scene.glossy_samples;
    let count = scene.spp * children;
    let share = 1.0 / children as f32;
    for &i in group {
        let i = i as usize;
        let (n, n_geo, mirror) = (out.shading_normal[i], out.normal[i], out.mirror[i]);
        let index = rays.sample()[i].wrapping_mul(children).wrapping_add(k);
        let (u, v) = scene.sampler.sample_2d(rays.pixel()[i], index, count, rays.key()[i], Dimension::Bounce);
        let wo = bsdf::sample_phong_lobe(mirror, m.ns, u, v);
        let cos = n.dot(wo);
        if cos <= 0.0 || n_geo.dot(wo) <= 0.0 {
            continue;
        }
        out.reflect_dir[i] = wo;
        out.reflect_weight[i] = rays.weight()[i] * bsdf::phong_lobe_weight(m.ks, m.ns, cos) * share;
        out.reflect_kind[i] = RayType::GlossyReflection;
        out.reflect_pdf[i] = children as f32 * bsdf::phong_lobe_pdf(m.ns, mirror.dot(wo));
    }
}

/// Exact unpolarised Fresnel reflectance of a smooth interface from index `n1` into index `n2`, for the cosine
/// `cos_i` (in `[0, 1]`) of the angle of incidence. Total internal reflection gives 1.
pub fn fresnel_dielectric(cos_i: f32, n1: f32, n2: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let eta = n1 / n2;
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let r_perp = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
    let r_par = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t);
    0.5 * (r_perp * r_perp + r_par * r_par)
}

/// Refraction direction of unit `d` through unit normal `n` (facing `d`'s origin side) with `eta = n1 / n2`, or
/// `None` under total internal reflection.
pub fn refract(d: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = -d.dot(n);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i).max(0.0);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((eta * d + (eta * cos_i - cos_t) * n).normalize())
}

/// The indices on both sides of a dielectric interface of material `material` for a ray in `medium`, and the
/// medium stack beyond it: inside or outside is read off the stack, not the triangle's winding.
#[inline]
fn interface(scene: &ShadingScene, material: u32, ior: f32, medium: MediumStack) -> (f32, f32, MediumStack) {
    if medium.contains(material) {
        let outer = medium.remove(material);
        (ior, scene.ior_of(outer.top()), outer)
    } else {
        (scene.ior_of(medium.top()), ior, medium.push(material))
    }
}

fn scatter_dielectric(
    scene: &ShadingScene,
    material: u32,
    m: &Dielectric,
    group: &[u32],
    rays: &RayStream<'_>,
    out: &mut Shaded<'_>,
) {
    for &i in group {
        let i = i as usize;
        let (w, d, n, n_geo) = (rays.weight()[i] * m.tint, out.incoming[i], out.shading_normal[i], out.normal[i]);
        let (n1, n2, beyond) = interface(scene, material, m.ior, rays.medium()[i]);
        let reflectance = fresnel_dielectric(-d.dot(n), n1, n2);
        out.reflect_dir[i] = out.mirror[i];
        out.reflect_weight[i] = w * reflectance;
        out.reflect_kind[i] = RayType::Reflection;
        out.reflect_pdf[i] = 0.0;
        if let Some(t) = refract(d, n, n1 / n2) {
            out.refract_dir[i] = keep_side(t, -n_geo);
            out.refract_weight[i] = w * (1.0 - reflectance);
            out.refract_kind[i] = RayType::Refraction;
            out.refract_medium[i] = beyond;
        }
    }
}

/// Child `k` of a rough dielectric hit (Walter et al. 2007, Phong microfacet distribution): a microfacet normal
/// `m` sampled with density `D(m) cos theta_m`, and through it both a reflected ray weighted `F w_m / M` and a
/// refracted one weighted `(1 - F) w_m / M`, with `w_m = |wo . m| G / (|wo . n| |m . n|)` ([`bsdf::microfacet_weight`]).
/// Splitting on Fresnel rather than choosing keeps the smooth case's behaviour; like it, radiance is not scaled by
/// the squared ratio of indices (it cancels for a camera outside a closed object). Children on the wrong side of
/// the geometric surface are dropped.
fn scatter_rough_dielectric(
    scene: &ShadingScene,
    material: u32,
    m: &Dielectric,
    k: u32,
    group: &[u32],
    rays: &RayStream<'_>,
    out: &mut Shaded<'_>,
) {
    let children = scene.glossy_samples;
    let count = scene.spp * children;
    let (a, share) = (m.microfacet_exponent(), 1.0 / children as f32);
    for &i in group {
        let i = i as usize;
        let (w, d, n, n_geo) = (rays.weight()[i] * m.tint, out.incoming[i], out.shading_normal[i], out.normal[i]);
        let index = rays.sample()[i].wrapping_mul(children).wrapping_add(k);
        let (u, v) = scene.sampler.sample_2d(rays.pixel()[i], index, count, rays.key()[i], Dimension::Bounce);
        let facet = bsdf::sample_microfacet(n, a, u, v);
        let wo = -d;
        let cos_o = wo.dot(facet);
        if cos_o <= 0.0 {
            continue;
        }
        let (n1, n2, beyond) = interface(scene, material, m.ior, rays.medium()[i]);
        let reflectance = fresnel_dielectric(cos_o, n1, n2);
        let r = reflect(d, facet);
        if r.dot(n) > 0.0 && r.dot(n_geo) > 0.0 {
            out.reflect_dir[i] = r;
            out.reflect_weight[i] = w * (reflectance * bsdf::microfacet_weight(a, wo, r, facet, n) * share);
            out.reflect_kind[i] = RayType::GlossyReflection;
            out.reflect_pdf[i] = 0.0;
        }
        if let Some(t) = refract(d, facet, n1 / n2).filter(|t| t.dot(n) < 0.0 && t.dot(n_geo) < 0.0) {
            out.refract_dir[i] = t;
            out.refract_weight[i] = w * ((1.0 - reflectance) * bsdf::microfacet_weight(a, wo, t, facet, n) * share);
            out.refract_kind[i] = RayType::GlossyRefraction;
            out.refract_medium[i] = beyond;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::Tile;
    use crate::rng::PathKey;
    use crate::scene::{Geometry, PointLight};
    use crate::stream::RayRecord;

    /// One triangle in the plane z = 0 (geometric normal +z) whose corner normals lean up to 60 degrees away from
    /// it, in different directions, so shading and geometric normals disagree strongly everywhere.
    fn tilted_scene(material: Material) -> ShadingScene {
        let lean = |x: f32, y: f32| Vec3::new(x, y, 1.0).normalize();
        let g = Geometry {
            positions: vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
            indices: vec![[0, 1, 2]],
            material_of: vec![0],
            normals: vec![lean(-1.7, 0.0), lean(1.2, -1.2), lean(0.0, 1.7)],
            normal_indices: vec![[0, 1, 2]],
        };
        let mut scene = crate::scene::default_scene();
        scene.geometry = g;
        scene.materials = vec![crate::scene::NamedMaterial { name: "m".into(), material }];
        // Lights on both sides and at grazing heights above the plane.
        scene.lights = [Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.0, 0.05), Vec3::new(0.0, 2.0, -3.0)]
            .map(|position| PointLight { position, intensity: Vec3::ONE }.into())
            .to_vec();
        ShadingScene::new(&scene).unwrap()
    }

    /// Rays from both sides of the plane at every angle down to grazing, aimed at points spread over the triangle.
    fn rays_at_the_triangle(arena: &Bump) -> (RayStream<'_>, HitStream<'_>) {
        let (mut rays, mut hits) = (RayStream::with_capacity_in(8192, arena), HitStream::with_capacity_in(8192, arena));
        for k in 0..4000u32 {
            let (u, v) = ((k % 61) as f32 / 61.0, (k % 53) as f32 / 53.0 * (1.0 - (k % 61) as f32 / 61.0));
            let target = (1.0 - u - v) * Vec3::new(-1.0, -1.0, 0.0) + u * Vec3::new(1.0, -1.0, 0.0) + v * Vec3::Y;
            let (theta, phi) = (std::f32::consts::FRAC_PI_2 * ((k / 7) % 97) as f32 / 96.0, k as f32 * 2.399);
            let side = if k % 2 == 0 { 1.0 } else { -1.0 };
            let to_origin = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), side * theta.cos().max(1e-3));
            let origin = target + 2.0 * to_origin.normalize();
            rays.push(RayRecord {
                origin,
                direction: target - origin,
                tnear: 0.0,
                tfar: f32::INFINITY,
                weight: Vec3::ONE,
                pixel: 0,
                sample: 0,
                depth: 1,
                kind: RayType::Reflection,
                // Every other pair of rays is inside the material (index 0) and leaves it.
                medium: if k % 4 < 2 { MediumStack::VACUUM } else { MediumStack::VACUUM.push(0) },
                run: 0,
                key: PathKey::ROOT,
                lobe_pdf: 0.0,
                time: 0.0,
            });
        }
        hits.reset(rays.len());
        hits.t.iter_mut().for_each(|t| *t = 1.0);
        hits.prim.iter_mut().for_each(|p| *p = 0);
        (rays, hits)
    }

    fn shade_all<'a>(
        scene: &ShadingScene,
        arena: &'a Bump,
        rays: &RayStream<'_>,
        hits: &HitStream<'_>,
    ) -> (Shaded<'a>, MaterialGroups<'a>) {
        let mut film = TileFilm::new_in(Tile { x0: 0, y0: 0, width: 1, height: 1 }, 1, arena);
        let mut groups = MaterialGroups::with_capacity_in(rays.len(), 1, arena);
        let mut out = Shaded::with_capacity_in(rays.len(), arena);
        shade(scene, rays, hits, &mut film, &mut groups, &mut out);
        scatter(scene, 0, rays, &groups, &mut out);
        assert_eq!(film.rejected, 0);
        (out, groups)
    }

    #[test]
    fn children_leave_on_their_geometric_side_whatever_the_shading_normal() {
        let arena = Bump::new();
        let (rays, hits) = rays_at_the_triangle(&arena);
        let glass = Material::Dielectric(Dielectric::smooth(1.5, Vec3::ONE));
        let mirror = Material::Mirror(Mirror { kr: Vec3::ONE });
        let (mut smooth_hits, mut flipped_reflections, mut flipped_refractions) = (0, 0, 0);
        for material in [glass, mirror] {
            let scene = tilted_scene(material);
            let (out, _) = shade_all(&scene, &arena, &rays, &hits);
            for i in 0..rays.len() {
                let (n, s) = (out.normal[i], out.shading_normal[i]);
                let d = rays.direction(i).normalize();
                assert!(n.dot(d) < 0.0 && s.dot(d) < 0.0 && s.dot(n) > 0.0, "ray {i}: normals {n} {s} for {d}");
                smooth_hits += usize::from(s != n);
                let r = out.reflect_dir[i];
                assert!(r.dot(n) > 0.0 && (r.length() - 1.0).abs() < 1e-5, "ray {i}: reflection {r} into {n}");
                flipped_reflections += usize::from(reflect(d, s).dot(n) <= 0.0);
                if out.refract_weight[i] != Vec3::ZERO {
                    let t = out.refract_dir[i];
                    assert!(t.dot(n) < 0.0 && (t.length() - 1.0).abs() < 1e-5, "ray {i}: refraction {t} out of {n}");
                    let eta = if rays.medium()[i] == MediumStack::VACUUM { 1.0 / 1.5 } else { 1.5 };
                    flipped_refractions += usize::from(refract(d, s, eta).is_some_and(|t| t.dot(n) >= 0.0));
                    // Fresnel splits the whole weight, whichever normal it used.
                    let total = out.reflect_weight[i] + out.refract_weight[i];
                    assert!((total - Vec3::ONE).abs().max_element() < 1e-5, "ray {i}: R + T = {total}");
                }
            }
        }
        // The input does exercise both rules: most hits are smooth, and some directions had to be mirrored.
        assert!(smooth_hits > rays.len(), "only {smooth_hits} smooth hits");
        assert!(flipped_reflections > 20 && flipped_refractions > 20, "{flipped_reflections} {flipped_refractions}");
    }

    #[test]
    fn lights_behind_the_geometric_surface_give_nothing() {
        let arena = Bump::new();
        let (rays, hits) = rays_at_the_triangle(&arena);
        let phong =
            Material::Phong(Phong { kd: Vec3::ONE, ks: Vec3::ONE, ns: 8.0, kr: Vec3::ONE, emission: Vec3::ZERO });
        let scene = tilted_scene(phong);
        let (mut out, groups) = shade_all(&scene, &arena, &rays, &hits);
        let n_rays = rays.len();
        let mut lit_by_shading_only = 0;
        for (l, light) in scene.lights.sources.iter().enumerate() {
            let LightSource::Point(light) = light else { unreachable!("point lights only") };
            shade_light(&scene, l, 0, 1, &rays, &groups, &mut out);
            for i in 0..n_rays {
                let (n, s, p) = (out.normal[i], out.shading_normal[i], out.position[i]);
                let wi = (light.position - p).normalize();
                let lit = out.light_weight[i] != Vec3::ZERO;
                assert_eq!(
                    lit,
                    wi.dot(n) > 0.0 && wi.dot(s) > 0.0,
                    "ray {i}, light {l}: normals {n} {s}, to light {wi}"
                );
                lit_by_shading_only += usize::from(wi.dot(s) > 0.0 && wi.dot(n) <= 0.0);
                assert!(out.reflect_dir[i].dot(n) > 0.0);
            }
        }
        assert!(lit_by_shading_only > 0, "no light was in front of a shading normal but behind the surface");
    }

    #[test]
    fn keep_side_mirrors_and_tilts() {
        let n = Vec3::Z;
        assert_eq!(keep_side(Vec3::new(0.6, 0.0, 0.8), n), Vec3::new(0.6, 0.0, 0.8));
        assert_eq!(keep_side(Vec3::new(0.6, 0.0, -0.8), n), Vec3::new(0.6, 0.0, 0.8));
        // In the plane: tilted off by a cosine of 1e-3.
        let k = keep_side(Vec3::X, n);
        assert!((k.dot(n) - 1e-3).abs() < 1e-6 && (k.length() - 1.0).abs() < 1e-6, "{k}");
        // Just below a plane whose normal is not an axis: mirroring the 1e-9 away is lost to rounding in every
        // component, and the direction is tilted instead; either way it ends up above the plane.
        let n = Vec3::ONE.normalize();
        for below in [1e-9f32, 1e-7, 1e-5, 1e-3] {
            let d = (Vec3::new(1.0, -1.0, 0.0).normalize() - below * n).normalize();
            let k = keep_side(d, n);
            assert!(k.dot(n) > 0.0 && (k.length() - 1.0).abs() < 1e-6, "{d} -> {k}");
        }
    }
}
