//! Stage 3, shade: what each hit does with its ray — direct lighting weights for the shadow rays, and the weights
//! and directions of the reflection and refraction rays — and the radiance of rays that leave the scene.
//!
//! Hits are grouped by material and each group is shaded by one loop specialised to its material, so the material
//! enum is matched once per group, not once per ray. Every ray's result depends only on that ray and its hit,
//! never on which other rays share its batch.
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
//!   triangle's plane ([`keep_side`]), which is continuous where the two agree and changes no weight;
//! - a light lights the hit only if it is in front of both normals: in front of the shading normal for the cosine,
//!   and of the geometric one because the shadow ray leaves on that side;
//! - whether a refraction enters or leaves a medium is read off the medium stack, never off either normal.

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
    /// Unit shading normals of each triangle's corners, `[Vec3::ZERO; 3]` for a flat triangle; empty when no
    /// triangle has any.
    pub shading_normals: Vec<[Vec3; 3]>,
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
        let shading_normals = if g.has_shading_normals() {
            (0..g.len()).map(|i| g.shading_normals(i).unwrap_or([Vec3::ZERO; 3])).collect()
        } else {
            Vec::new()
        };
        ShadingScene {
            normals,
            shading_normals,
            corners,
            material_of: g.material_of.clone(),
            materials: scene.materials.iter().map(|m| m.material.clone()).collect(),
            lights: scene.lights.clone(),
            background: scene.background,
        }
    }

    /// The unit shading normal of triangle `prim` at barycentric coordinates `(v, w)`, or `None` for a flat
    /// triangle (or interpolated normals that cancel).
    #[inline]
    fn shading_normal(&self, prim: usize, v: f32, w: f32) -> Option<Vec3> {
        let [a, b, c] = self.shading_normals.get(prim)?;
        if *a == Vec3::ZERO {
            return None;
        }
        let n = ((1.0 - v - w) * *a + v * *b + w * *c).normalize_or_zero();
        (n != Vec3::ZERO).then_some(n)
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
    /// Unit geometric normal, turned to face the incoming ray: the side children are offset to.
    pub normal: BVec<'a, Vec3>,
    /// Unit shading normal, in the hemisphere of [`Shaded::normal`] and facing the incoming ray; equal to it on
    /// flat triangles and where the ray comes from behind the interpolated normal.
    pub shading_normal: BVec<'a, Vec3>,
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
            shading_normal: BVec::with_capacity_in(capacity, arena),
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
            shading_normal = Vec3::ZERO,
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
        let (position, [v, w]) = on_triangle(p, corners);
        out.position[i] = position;
        out.extent[i] = corners[0].abs().max(corners[1].abs()).max(corners[2].abs()).max_element();
        let n_geo = if n_geo.dot(d) > 0.0 { -n_geo } else { n_geo };
        out.normal[i] = n_geo;
        out.shading_normal[i] = match scene.shading_normal(prim as usize, v, w) {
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

/// Lambertian plus normalised Phong: `kd / pi + ks (ns + 2) / (2 pi) cos^ns(alpha)`, where `alpha` is the angle
/// between the light direction and the mirror direction of the view ray. Cosines are taken with the shading
/// normal; a light behind the geometric surface gives nothing (see the module notes).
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
        let (w, d, p, n) = (weight_of(rays, i), direction_of(rays, i), out.position[i], out.shading_normal[i]);
        let n_geo = out.normal[i];
        let mirror = keep_side(reflect(d, n), n_geo);
        if m.emission != Vec3::ZERO {
            film.add_ray(rays, i, m.emission);
        }
        for (l, light) in scene.lights.iter().enumerate() {
            let to_light = light.position - p;
            let r2 = to_light.length_squared();
            let wi = to_light / r2.sqrt();
            let cos = n.dot(wi);
            if cos <= 0.0 || n_geo.dot(wi) <= 0.0 || !r2.is_normal() {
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
        out.reflect_dir[i] = keep_side(reflect(direction_of(rays, i), out.shading_normal[i]), out.normal[i]);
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
        let (w, d, n, n_geo) =
            (weight_of(rays, i) * m.tint, direction_of(rays, i), out.shading_normal[i], out.normal[i]);
        let medium = rays.medium[i];
        // Inside or outside is read off the medium stack, not the triangle's winding.
        let (n1, n2, beyond) = if medium.contains(material) {
            let outer = medium.remove(material);
            (m.ior, scene.ior_of(outer.top()), outer)
        } else {
            (scene.ior_of(medium.top()), m.ior, medium.push(material))
        };
        let reflectance = fresnel_dielectric(-d.dot(n), n1, n2);
        out.reflect_dir[i] = keep_side(reflect(d, n), n_geo);
        out.reflect_weight[i] = w * reflectance;
        if let Some(t) = refract(d, n, n1 / n2) {
            out.refract_dir[i] = keep_side(t, -n_geo);
            out.refract_weight[i] = w * (1.0 - reflectance);
            out.refract_medium[i] = beyond;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::Tile;
    use crate::scene::Geometry;
    use crate::stream::{RayRecord, RayType};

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
            .map(|position| PointLight { position, intensity: Vec3::ONE })
            .to_vec();
        ShadingScene::new(&scene)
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
            });
        }
        hits.reset(rays.len());
        hits.t.iter_mut().for_each(|t| *t = 1.0);
        hits.prim.iter_mut().for_each(|p| *p = 0);
        (rays, hits)
    }

    fn shade_all<'a>(scene: &ShadingScene, arena: &'a Bump, rays: &RayStream<'_>, hits: &HitStream<'_>) -> Shaded<'a> {
        let mut film = TileFilm::new_in(Tile { x0: 0, y0: 0, width: 1, height: 1 }, 1, arena);
        let mut groups = MaterialGroups::with_capacity_in(rays.len(), 1, arena);
        let mut out = Shaded::with_capacity_in(rays.len(), scene.lights.len(), arena);
        shade(scene, rays, hits, &mut film, &mut groups, &mut out);
        assert_eq!(film.rejected, 0);
        out
    }

    #[test]
    fn children_leave_on_their_geometric_side_whatever_the_shading_normal() {
        let arena = Bump::new();
        let (rays, hits) = rays_at_the_triangle(&arena);
        let glass = Material::Dielectric(Dielectric { ior: 1.5, tint: Vec3::ONE });
        let mirror = Material::Mirror(Mirror { kr: Vec3::ONE });
        let (mut smooth_hits, mut flipped_reflections, mut flipped_refractions) = (0, 0, 0);
        for material in [glass, mirror] {
            let scene = tilted_scene(material);
            let out = shade_all(&scene, &arena, &rays, &hits);
            for i in 0..rays.len() {
                let (n, s) = (out.normal[i], out.shading_normal[i]);
                let d = direction_of(&rays, i);
                assert!(n.dot(d) < 0.0 && s.dot(d) < 0.0 && s.dot(n) > 0.0, "ray {i}: normals {n} {s} for {d}");
                smooth_hits += usize::from(s != n);
                let r = out.reflect_dir[i];
                assert!(r.dot(n) > 0.0 && (r.length() - 1.0).abs() < 1e-5, "ray {i}: reflection {r} into {n}");
                flipped_reflections += usize::from(reflect(d, s).dot(n) <= 0.0);
                if out.refract_weight[i] != Vec3::ZERO {
                    let t = out.refract_dir[i];
                    assert!(t.dot(n) < 0.0 && (t.length() - 1.0).abs() < 1e-5, "ray {i}: refraction {t} out of {n}");
                    let eta = if rays.medium[i] == MediumStack::VACUUM { 1.0 / 1.5 } else { 1.5 };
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
        let out = shade_all(&scene, &arena, &rays, &hits);
        let n_rays = rays.len();
        let mut lit_by_shading_only = 0;
        for i in 0..n_rays {
            let (n, s, p) = (out.normal[i], out.shading_normal[i], out.position[i]);
            for (l, light) in scene.lights.iter().enumerate() {
                let wi = (light.position - p).normalize();
                let lit = out.light_weight[l * n_rays + i] != Vec3::ZERO;
                assert_eq!(
                    lit,
                    wi.dot(n) > 0.0 && wi.dot(s) > 0.0,
                    "ray {i}, light {l}: normals {n} {s}, to light {wi}"
                );
                lit_by_shading_only += usize::from(wi.dot(s) > 0.0 && wi.dot(n) <= 0.0);
            }
            assert!(out.reflect_dir[i].dot(n) > 0.0);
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
