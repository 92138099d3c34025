//! Stage 3, shade: what each hit does with its ray — direct lighting weights for the shadow rays, and the weights
//! and directions of the reflection and refraction rays — and the radiance of rays that leave the scene.
//!
//! Hits are grouped by material and each group is shaded by one loop specialised to its material, so the material
//! enum is matched once per group, not once per ray. Every ray's result depends only on that ray and its hit,
//! never on which other rays share its batch.

use std::f32::consts::PI;

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use glam::Vec3;

use crate::film::TileFilm;
use crate::ray::Hit;
use crate::scene::{Dielectric, Material, Mirror, Phong, PointLight, Scene};
use crate::stream::{HitStream, MediumStack, RayStream};

/// What shading needs of a scene, laid out for lookups by triangle.
pub struct ShadingScene {
    /// Unit geometric normal per triangle (zero for degenerate triangles, which are never hit).
    pub normals: Vec<Vec3>,
    /// The corners of each triangle.
    pub corners: Vec<[Vec3; 3]>,
    /// Material index per triangle.
    pub material_of: Vec<u32>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Point lights.
    pub lights: Vec<PointLight>,
    /// Radiance of escaping rays.
    pub background: Vec3,
}

impl ShadingScene {
    /// Precomputes normals and flattens materials.
    pub fn new(scene: &Scene) -> Self {
        let g = &scene.geometry;
        let (normals, corners) = (0..g.len())
            .map(|i| {
                let [a, b, c] = g.triangle(i);
                ((b - a).cross(c - a).normalize_or_zero(), [a, b, c])
            })
            .unzip();
        ShadingScene {
            normals,
            corners,
            material_of: g.material_of.clone(),
            materials: scene.materials.iter().map(|m| m.material.clone()).collect(),
            lights: scene.lights.clone(),
            background: scene.background,
        }
    }

    fn ior_of(&self, medium: Option<u32>) -> f32 {
        match medium.map(|m| &self.materials[m as usize]) {
            Some(Material::Dielectric(d)) => d.ior,
            _ => 1.0,
        }
    }
}

/// Marks a ray that hit nothing in [`Shaded::material`].
pub const NO_MATERIAL: u32 = u32::MAX;

/// Per-ray results of shading a batch, in the worker's arena. Weights are final throughputs: zero means "spawn
/// nothing".
pub struct Shaded<'a> {
    /// Material of the hit, [`NO_MATERIAL`] on a miss.
    pub material: BVec<'a, u32>,
    /// Hit position.
    pub position: BVec<'a, Vec3>,
    /// Unit geometric normal, turned to face the incoming ray.
    pub normal: BVec<'a, Vec3>,
    /// Largest coordinate magnitude of the hit triangle's corners: the scale of the hit position's rounding
    /// error, which [`crate::spawn::offset_origin_scaled`] offsets by.
    pub extent: BVec<'a, f32>,
    /// Direction of the mirror reflection.
    pub reflect_dir: BVec<'a, Vec3>,
    /// Throughput of the reflection ray.
    pub reflect_weight: BVec<'a, Vec3>,
    /// Direction of the refracted ray.
    pub refract_dir: BVec<'a, Vec3>,
    /// Throughput of the refracted ray.
    pub refract_weight: BVec<'a, Vec3>,
    /// The media the refracted ray travels in.
    pub refract_medium: BVec<'a, MediumStack>,
    /// Unoccluded contribution of light `l` for ray `i` at `l * len + i`.
    pub light_weight: BVec<'a, Vec3>,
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

impl<'a> Shaded<'a> {
    /// Empty results with room for `capacity` rays and `lights` lights.
    pub fn with_capacity_in(capacity: usize, lights: usize, arena: &'a Bump) -> Self {
        Shaded {
            material: BVec::with_capacity_in(capacity, arena),
            position: BVec::with_capacity_in(capacity, arena),
            normal: BVec::with_capacity_in(capacity, arena),
            extent: BVec::with_capacity_in(capacity, arena),
            reflect_dir: BVec::with_capacity_in(capacity, arena),
            reflect_weight: BVec::with_capacity_in(capacity, arena),
            refract_dir: BVec::with_capacity_in(capacity, arena),
            refract_weight: BVec::with_capacity_in(capacity, arena),
            refract_medium: BVec::with_capacity_in(capacity, arena),
            light_weight: BVec::with_capacity_in(capacity * lights, arena),
        }
    }

    fn reset(&mut self, n: usize, lights: usize) {
        macro_rules! fill {
            ($($field:ident = $value:expr),*) => { $( self.$field.clear(); self.$field.resize(n, $value); )* };
        }
        fill!(
            material = NO_MATERIAL,
            position = Vec3::ZERO,
            normal = Vec3::ZERO,
            extent = 0.0,
            reflect_dir = Vec3::ZERO,
            reflect_weight = Vec3::ZERO,
            refract_dir = Vec3::ZERO,
            refract_weight = Vec3::ZERO,
            refract_medium = MediumStack::VACUUM
        );
        self.light_weight.clear();
        self.light_weight.resize(n * lights, Vec3::ZERO);
    }

    /// Number of rays shaded.
    pub fn len(&self) -> usize {
        self.material.len()
    }

    /// True when nothing was shaded.
    pub fn is_empty(&self) -> bool {
        self.material.is_empty()
    }
}

/// Shades a traced batch: escaping rays add the background to the film, emitters add their emission, and every
/// hit gets its light weights and its reflection and refraction rays in `out`.
pub fn shade(
    scene: &ShadingScene,
    rays: &RayStream<'_>,
    hits: &HitStream<'_>,
    film: &mut TileFilm<'_>,
    groups: &mut MaterialGroups<'_>,
    out: &mut Shaded<'_>,
) {
    let n = rays.len();
    out.reset(n, scene.lights.len());
    for i in 0..n {
        let prim = hits.prim[i];
        if prim == Hit::MISS {
            if scene.background != Vec3::ZERO {
                film.add_ray(rays, i, scene.background);
            }
            continue;
        }
        let d = Vec3::new(rays.dx[i], rays.dy[i], rays.dz[i]);
        let n_geo = scene.normals[prim as usize];
        out.material[i] = scene.material_of[prim as usize];
        let p = Vec3::new(rays.ox[i], rays.oy[i], rays.oz[i]) + hits.t[i] * d;
        let corners = &scene.corners[prim as usize];
        out.position[i] = on_triangle(p, corners);
        out.extent[i] = corners[0].abs().max(corners[1].abs()).max(corners[2].abs()).max_element();
        out.normal[i] = if n_geo.dot(d) > 0.0 { -n_geo } else { n_geo };
    }
    groups.sort(scene.materials.len(), &out.material);
    for (m, material) in scene.materials.iter().enumerate() {
        let group = groups.group(m);
        if group.is_empty() {
            continue;
        }
        match material {
            Material::Phong(p) => shade_phong(scene, p, group, rays, film, out),
            Material::Mirror(p) => shade_mirror(p, group, rays, out),
            Material::Dielectric(p) => shade_dielectric(scene, m as u32, p, group, rays, out),
        }
    }
}

/// The point of the triangle nearest `p`, rebuilt from barycentric coordinates.
///
/// `o + t d` carries an error proportional to the ray's origin and length, which on a large scene exceeds the
/// spawn offset and causes shadow acne. A point rebuilt as a weighted sum of the corners has an error proportional
/// to the corners' own coordinates, which is what the ULP-based offset of [`crate::spawn::offset_origin_scaled`]
/// assumes.
#[inline]
fn on_triangle(p: Vec3, [a, b, c]: &[Vec3; 3]) -> Vec3 {
    let (e0, e1, ep) = (*b - *a, *c - *a, p - *a);
    let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
    let (d20, d21) = (ep.dot(e0), ep.dot(e1));
    let denom = d00 * d11 - d01 * d01;
    if denom.is_nan() || denom == 0.0 {
        return p;
    }
    let v = ((d11 * d20 - d01 * d21) / denom).clamp(0.0, 1.0);
    let w = ((d00 * d21 - d01 * d20) / denom).clamp(0.0, 1.0 - v);
    (1.0 - v - w) * *a + v * *b + w * *c
}

#[inline]
fn weight_of(rays: &RayStream<'_>, i: usize) -> Vec3 {
    rays.weight(i)
}

#[inline]
fn direction_of(rays: &RayStream<'_>, i: usize) -> Vec3 {
    Vec3::new(rays.dx[i], rays.dy[i], rays.dz[i]).normalize()
}

/// Mirror direction of `d` about the unit normal `n`.
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// Lambertian plus normalised Phong: `kd / pi + ks (ns + 2) / (2 pi) cos^ns(alpha)`, where `alpha` is the angle
/// between the light direction and the mirror direction of the view ray.
fn shade_phong(
    scene: &ShadingScene,
    m: &Phong,
    group: &[u32],
    rays: &RayStream<'_>,
    film: &mut TileFilm<'_>,
    out: &mut Shaded<'_>,
) {
    let n_rays = out.len();
    let diffuse = m.kd / PI;
    let specular = m.ks * ((m.ns + 2.0) / (2.0 * PI));
    let has_specular = m.ks != Vec3::ZERO;
    for &i in group {
        let i = i as usize;
        let (w, d, p, n) = (weight_of(rays, i), direction_of(rays, i), out.position[i], out.normal[i]);
        let mirror = reflect(d, n);
        if m.emission != Vec3::ZERO {
            film.add_ray(rays, i, m.emission);
        }
        for (l, light) in scene.lights.iter().enumerate() {
            let to_light = light.position - p;
            let r2 = to_light.length_squared();
            let wi = to_light / r2.sqrt();
            let cos = n.dot(wi);
            if cos <= 0.0 || !r2.is_normal() {
                continue;
            }
            let mut f = diffuse;
            if has_specular {
                f += specular * mirror.dot(wi).max(0.0).powf(m.ns);
            }
            out.light_weight[l * n_rays + i] = w * f * light.intensity * (cos / r2);
        }
        if m.kr != Vec3::ZERO {
            out.reflect_dir[i] = mirror;
            out.reflect_weight[i] = w * m.kr;
        }
    }
}

fn shade_mirror(m: &Mirror, group: &[u32], rays: &RayStream<'_>, out: &mut Shaded<'_>) {
    for &i in group {
        let i = i as usize;
        out.reflect_dir[i] = reflect(direction_of(rays, i), out.normal[i]);
        out.reflect_weight[i] = weight_of(rays, i) * m.kr;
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

fn shade_dielectric(
    scene: &ShadingScene,
    material: u32,
    m: &Dielectric,
    group: &[u32],
    rays: &RayStream<'_>,
    out: &mut Shaded<'_>,
) {
    for &i in group {
        let i = i as usize;
        let (w, d, n) = (weight_of(rays, i) * m.tint, direction_of(rays, i), out.normal[i]);
        let medium = rays.medium[i];
        // Inside or outside is read off the medium stack, not the triangle's winding.
        let (n1, n2, beyond) = if medium.contains(material) {
            let outer = medium.remove(material);
            (m.ior, scene.ior_of(outer.top()), outer)
        } else {
            (scene.ior_of(medium.top()), m.ior, medium.push(material))
        };
        let reflectance = fresnel_dielectric(-d.dot(n), n1, n2);
        out.reflect_dir[i] = reflect(d, n);
        out.reflect_weight[i] = w * reflectance;
        if let Some(t) = refract(d, n, n1 / n2) {
            out.refract_dir[i] = t;
            out.refract_weight[i] = w * (1.0 - reflectance);
            out.refract_medium[i] = beyond;
        }
    }
}
