//! Lights as the renderer samples them: point lights as they are, area lights as emissive triangles sampled by
//! area.
//!
//! An area light ([`crate::scene::AreaLight`]) is every triangle of one emissive material. A point on it is chosen
//! uniformly by area: a triangle with probability proportional to its area (a binary search in the cumulative
//! areas), then a point uniformly inside it (pbrt-v4's area-preserving map, which keeps stratified input
//! stratified). The density is `1 / A` per unit area for a light of total area `A`, and
//! `|x - y|^2 / (A |cos theta_y|)` per unit solid angle seen from `x` (Veach 1997, 8.2.2); the estimator of
//! reflected radiance is `Le f |cos theta_x| |cos theta_y| / (|x - y|^2 pdf_A)`, times visibility.
//!
//! Emission is one-sided: a triangle emits from the side its geometric normal `(b - a) x (c - a)` points to.
//!
//! **A moving area light** (some of its triangles move over the open shutter) is sampled where it is at the shadow
//! ray's time, which is its path's: the triangle is chosen by its mean area over the shutter's keys (a choice that
//! does not depend on the time, so the sample stays keyed as for a still light), and the point uniformly inside it
//! as the traversal interpolates it at that time ([`crate::bvh::motion::lerp_corners`]). The density per unit area
//! at time `t` is then `P(k) / A_k(t)`, which the emitter reports with each point ([`LightPoint::area`]) and for
//! any triangle a glossy child meets ([`AreaEmitter::area_at`]), so the estimator stays unbiased at every time.

use glam::Vec3;

use crate::bvh::motion::lerp_corners;
use crate::bvh::ShutterTimes;
use crate::scene::{Light, PointLight, Scene};
use crate::{Error, Result};

/// A point sampled on an area light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightPoint {
    /// The point, on the triangle.
    pub position: Vec3,
    /// The triangle's unit front normal: the light emits into the hemisphere it points to.
    pub normal: Vec3,
    /// The largest coordinate magnitude of the triangle's corners: the scale of `position`'s rounding error.
    pub extent: f32,
    /// The point's density per unit area is `1 / area`: the light's area for a still light; for a moving one, the
    /// triangle's area at the time over the probability of choosing it.
    pub area: f32,
}

/// A moving area light's triangles at the shutter's keys, and the time-independent probability of choosing each.
#[derive(Clone, Debug, PartialEq)]
pub struct EmitterMotion {
    /// The shutter and its keys.
    pub times: ShutterTimes,
    /// The scene's index of each of the light's triangles, increasing (the order of its `cdf`).
    pub ids: Vec<u32>,
    /// Per key, per triangle of the light: its corners.
    pub keys: Vec<Vec<[Vec3; 3]>>,
    /// Per triangle: the probability of choosing it (its mean area over the keys over the sum of those).
    pub chance: Vec<f32>,
}

/// An area light prepared for sampling: its triangles' corners and front normals, and their cumulative areas.
#[derive(Clone, Debug, PartialEq)]
pub struct AreaEmitter {
    /// The emissive material.
    pub material: u32,
    /// Emitted radiance, from the front side.
    pub radiance: Vec3,
    /// Total area of the triangles (at the frame's time, for a moving light).
    pub area: f32,
    corners: Vec<[Vec3; 3]>,
    /// A still light's front normal per triangle; empty for a moving light, whose normals are taken at the
    /// sample's time ([`AreaEmitter::sample`]).
    normals: Vec<Vec3>,
    /// `cdf[k]`: the areas of triangles `0..=k` over the total (mean areas over the keys, for a moving light); the
    /// last is exactly 1.
    cdf: Vec<f32>,
    /// The light's triangles over the shutter, when some of them move while it is open; `None` for a still light.
    pub motion: Option<Box<EmitterMotion>>,
}

/// The running sums of `areas` over their total, the last exactly 1, or `None` when the total cannot be sampled.
fn cumulative(areas: &[f64]) -> Option<(f64, Vec<f32>)> {
    let total: f64 = areas.iter().sum();
    if !is_usable_area(total) {
        return None;
    }
    let mut running = 0.0;
    let mut cdf: Vec<f32> = areas
        .iter()
        .map(|a| {
            running += a;
            (running / total) as f32
        })
        .collect();
    // Rounding may leave the last a hair below 1; a sample of u close to 1 must still find a triangle.
    if let Some(last) = cdf.last_mut() {
        *last = 1.0;
    }
    Some((total, cdf))
}

impl AreaEmitter {
    /// The emitter made of `triangles` (corner triples) emitting `radiance`, or `None` when they have no area.
    pub fn new(material: u32, radiance: Vec3, triangles: &[[Vec3; 3]]) -> Option<AreaEmitter> {
        let areas: Vec<f64> = triangles.iter().map(triangle_area).collect();
        let (total, cdf) = cumulative(&areas)?;
        let normals = triangles.iter().map(|[a, b, c]| (*b - *a).cross(*c - *a).normalize_or_zero()).collect();
        let corners = triangles.to_vec();
        Some(AreaEmitter { material, radiance, area: total as f32, corners, normals, cdf, motion: None })
    }

    /// The emitter made of the scene's triangles `ids` (increasing), `frame` their corners at the frame's time and
    /// `keys` at each of the shutter's keys (`times`), or `None` when their mean area over the keys is none. Its
    /// triangles are chosen by that mean area, so one that has area at some key is sampled at every time.
    pub fn moving(
        material: u32,
        radiance: Vec3,
        frame: &[[Vec3; 3]],
        times: ShutterTimes,
        ids: Vec<u32>,
        keys: Vec<Vec<[Vec3; 3]>>,
    ) -> Option<AreaEmitter> {
        let n = keys.len() as f64;
        let areas: Vec<f64> =
            (0..ids.len()).map(|k| keys.iter().map(|key| triangle_area(&key[k])).sum::<f64>() / n).collect();
        let (total, cdf) = cumulative(&areas)?;
        let chance = areas.iter().map(|a| (a / total) as f32).collect();
        let area = frame.iter().map(triangle_area).sum::<f64>() as f32;
        let motion = Some(Box::new(EmitterMotion { times, ids, keys, chance }));
        Some(AreaEmitter { material, radiance, area, corners: frame.to_vec(), normals: Vec::new(), cdf, motion })
    }

    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        self.corners.len()
    }

    /// The point for the sample `(u, v)` in `[0, 1)^2` at time `time`: uniform by area over the light (a still
    /// one; a moving one at `time`, see the module notes). `u` picks the triangle and is then rescaled to the
    /// triangle's share, so the pair stays stratified.
    #[inline]
    pub fn sample(&self, u: f32, v: f32, time: f32) -> LightPoint {
        let k = self.cdf.partition_point(|&c| c <= u).min(self.cdf.len() - 1);
        let lo = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let width = self.cdf[k] - lo;
        let u = if width > 0.0 { ((u - lo) / width).clamp(0.0, 1.0 - f32::EPSILON / 2.0) } else { 0.5 };
        let [b0, b1] = uniform_triangle(u, v);
        let Some(m) = &self.motion else {
            let [a, b, c] = self.corners[k];
            return LightPoint {
                position: b0 * a + b1 * b + (1.0 - b0 - b1) * c,
                normal: self.normals[k],
                extent: a.abs().max(b.abs()).max(c.abs()).max_element(),
                area: self.area,
            };
        };
        let [a, b, c] = m.corners_at(k, time);
        LightPoint {
            position: b0 * a + b1 * b + (1.0 - b0 - b1) * c,
            normal: (b - a).cross(c - a).normalize_or_zero(),
            extent: a.abs().max(b.abs()).max(c.abs()).max_element(),
            area: m.density_area(k, &[a, b, c]),
        }
    }

    /// The `area` of [`LightPoint`] for a point of the scene's triangle `prim` (one of the light's) at time `time`:
    /// the light's area for a still light.
    #[inline]
    pub fn area_at(&self, prim: u32, time: f32) -> f32 {
        match &self.motion {
            None => self.area,
            Some(m) => match m.ids.binary_search(&prim) {
                Ok(k) => m.density_area(k, &m.corners_at(k, time)),
                Err(_) => self.area,
            },
        }
    }

    /// The density of a still light's [`AreaEmitter::sample`] per unit area: `1 / area`.
    #[inline]
    pub fn pdf_area(&self) -> f32 {
        1.0 / self.area
    }

    /// The density per unit solid angle of a point whose density per unit area is `1 / area` ([`LightPoint::area`]),
    /// seen from a point at `distance` from it whose normal makes the cosine `cos_light` with the direction back
    /// to it, or 0 for a point behind the light.
    #[inline]
    pub fn pdf_solid_angle(area: f32, distance: f32, cos_light: f32) -> f32 {
        if cos_light <= 0.0 {
            0.0
        } else {
            distance * distance / (cos_light * area)
        }
    }
}

impl EmitterMotion {
    /// Triangle `k`'s corners at time `t`, as the motion BVH meets it.
    #[inline]
    fn corners_at(&self, k: usize, t: f32) -> [Vec3; 3] {
        let (key, s) = self.times.place(t);
        lerp_corners(&self.keys[key][k], &self.keys[key + 1][k], s)
    }

    /// `1 / density` per unit area of triangle `k` with `corners`: its area over the chance of choosing it.
    #[inline]
    fn density_area(&self, k: usize, corners: &[Vec3; 3]) -> f32 {
        (triangle_area(corners) / f64::from(self.chance[k])) as f32
    }
}

/// The area of a triangle as an emitter counts it: in `f64`, and 0 when it is not finite (a triangle whose area
/// overflows cannot be sampled).
pub(crate) fn triangle_area([a, b, c]: &[Vec3; 3]) -> f64 {
    let area = 0.5 * (b.as_dvec3() - a.as_dvec3()).cross(c.as_dvec3() - a.as_dvec3()).length();
    if area.is_finite() {
        area
    } else {
        0.0
    }
}

/// True when an emitter's total area (a sum of [`triangle_area`]s) can be sampled: positive, and a normal `f32`
/// so that its density `1 / area` is finite. Also false for a NaN total.
pub(crate) fn is_usable_area(total: f64) -> bool {
    total > 0.0 && (total as f32).is_normal()
}

/// Barycentric weights `(b0, b1)` of the first two corners for a uniform point of a triangle, from `(u, v)` in
/// `[0, 1)^2`: pbrt-v4's `SampleUniformTriangle`, an area-preserving map that keeps strata compact.
#[inline]
pub fn uniform_triangle(u: f32, v: f32) -> [f32; 2] {
    if u < v {
        let b0 = u / 2.0;
        [b0, v - b0]
    } else {
        let b1 = v / 2.0;
        [u - b1, b1]
    }
}

/// A scene's lights as the renderer samples them.
#[derive(Clone, Debug, PartialEq)]
pub enum LightSource {
    /// A point light.
    Point(PointLight),
    /// An area light.
    Area(AreaEmitter),
}

/// The lights of a scene, in scene order, with the lookup from an emissive material to its area light.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Lights {
    /// The lights, in [`Scene::lights`] order.
    pub sources: Vec<LightSource>,
    /// Per material: the index in `sources` of its area light, or [`Lights::NONE`].
    pub emitter_of: Vec<u32>,
}

impl Lights {
    /// No light for this material.
    pub const NONE: u32 = u32::MAX;

    /// Prepares `scene`'s lights.
    ///
    /// # Errors
    /// [`Error::Setting`] for an area light naming a material the scene does not have, one that emits nothing,
    /// one named by two lights, or one whose triangles have no area.
    pub fn new(scene: &Scene) -> Result<Lights> {
        let mut emitter_of = vec![Self::NONE; scene.materials.len()];
        let mut sources = Vec::with_capacity(scene.lights.len());
        // The triangles that move over the open shutter: a light with one of them is sampled at each ray's time.
        let moving = scene.shutter_geometry.as_ref().map_or(Vec::new(), |sg| sg.moving_triangles(&scene.geometry));
        for (l, light) in scene.lights.iter().enumerate() {
            match light {
                Light::Point(p) => sources.push(LightSource::Point(p.clone())),
                Light::Area(a) => {
                    let m = a.material as usize;
                    let Some(material) = scene.materials.get(m) else {
                        return Err(Error::Setting(format!("area light {l} names material {m}, which does not exist")));
                    };
                    let radiance = material.material.emission();
                    if radiance == Vec3::ZERO {
                        let msg = format!("area light {l}: material `{}` emits nothing", material.name);
                        return Err(Error::Setting(msg));
                    }
                    if emitter_of[m] != Self::NONE {
                        let msg = format!("area light {l}: material `{}` is already a light", material.name);
                        return Err(Error::Setting(msg));
                    }
                    let g = &scene.geometry;
                    let ids: Vec<u32> =
                        (0..g.len() as u32).filter(|&t| g.material_of[t as usize] == a.material).collect();
                    let triangles: Vec<[Vec3; 3]> = ids.iter().map(|&t| g.triangle(t as usize)).collect();
                    let emitter = match scene.shutter_geometry.as_ref() {
                        Some(sg) if ids.iter().any(|t| moving.binary_search(t).is_ok()) => {
                            let keys = (0..sg.positions.len())
                                .map(|key| {
                                    let p = &sg.positions[key];
                                    ids.iter().map(|&t| g.indices[t as usize].map(|v| p[v as usize])).collect()
                                })
                                .collect();
                            AreaEmitter::moving(a.material, radiance, &triangles, sg.times, ids, keys)
                        }
                        _ => AreaEmitter::new(a.material, radiance, &triangles),
                    };
                    let Some(emitter) = emitter else {
                        let msg =
                            format!("area light {l}: material `{}` has no triangle of positive area", material.name);
                        return Err(Error::Setting(msg));
                    };
                    emitter_of[m] = sources.len() as u32;
                    sources.push(LightSource::Area(emitter));
                }
            }
        }
        Ok(Lights { sources, emitter_of })
    }

    /// Number of lights.
    pub fn len(&self) -> usize {
        self.sources.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.sources.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{sample_2d, Dimension, PathKey};

    fn emitter() -> AreaEmitter {
        // A unit square (two triangles) and a long thin triangle: areas 0.5, 0.5 and 1.5.
        let tris = [
            [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)],
            [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            [Vec3::new(2.0, 0.0, 0.0), Vec3::new(5.0, 0.0, 0.0), Vec3::new(2.0, 1.0, 0.0)],
        ];
        AreaEmitter::new(0, Vec3::ONE, &tris).unwrap()
    }

    #[test]
    fn points_are_uniform_by_area_over_all_triangles() {
        let e = emitter();
        assert_eq!(e.area, 2.5);
        assert_eq!(e.pdf_area(), 0.4);
        // Count samples in 1/4-unit cells of the plane: every cell fully inside the light gets area * n / A.
        let n = 1u32 << 16;
        let mut cells = std::collections::HashMap::<(i32, i32), u32>::new();
        for i in 0..n {
            let (u, v) = sample_2d(5, i, PathKey::ROOT, Dimension::Light(0));
            let p = e.sample(u, v, 0.0);
            assert_eq!(p.position.z, 0.0);
            assert_eq!(p.normal, Vec3::Z);
            *cells.entry(((p.position.x * 4.0).floor() as i32, (p.position.y * 4.0).floor() as i32)).or_default() += 1;
        }
        let expected = f64::from(n) * (1.0 / 16.0) / 2.5;
        for (cell, inside) in [((0, 0), true), ((3, 3), true), ((1, 2), true), ((8, 1), true), ((11, 3), false)] {
            let got = f64::from(cells.get(&cell).copied().unwrap_or(0));
            if inside {
                // Stratified points: far tighter than the sqrt(n) of independent ones.
                assert!((got - expected).abs() < 0.02 * expected, "cell {cell:?}: {got} against {expected}");
            } else {
                assert!(got < expected, "cell {cell:?} straddles the hypotenuse");
            }
        }
        let total: u32 = cells.values().sum();
        assert_eq!(total, n);
    }

    #[test]
    fn the_solid_angle_density_integrates_to_the_solid_angle_sampled() {
        // Seen from a point 2 above the square's centre, E[1 / pdf_omega] over light samples is the solid angle the
        // light subtends: for the whole 2.5-unit light, integrate 1/pdf directly against Lambert's polygon formula
        // for the unit square alone (the thin triangle contributes separately, so sample the square by itself).
        let square = AreaEmitter::new(
            0,
            Vec3::ONE,
            &[[Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)], [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]],
        )
        .unwrap();
        let x = Vec3::new(0.5, 0.5, 2.0);
        let n = 1u32 << 14;
        let mut omega = 0.0f64;
        for i in 0..n {
            let (u, v) = sample_2d(9, i, PathKey::ROOT, Dimension::Light(0));
            let p = square.sample(u, v, 0.0);
            let to = x - p.position;
            let d = to.length();
            omega += 1.0 / f64::from(AreaEmitter::pdf_solid_angle(p.area, d, p.normal.dot(to / d)));
        }
        omega /= f64::from(n);
        // Solid angle of a square of side s at distance h over its centre: 4 asin(s^2 / (s^2 + 4 h^2)).
        let exact = 4.0 * (1.0f64 / (1.0 + 16.0)).asin();
        assert!((omega - exact).abs() < 1e-4 * exact, "{omega} against {exact}");
        assert_eq!(AreaEmitter::pdf_solid_angle(square.area, 1.0, -0.5), 0.0, "behind the light");
    }

    /// A moving light: a unit square that slides and grows over a two-segment shutter. At every time its points lie
    /// on the square as it is then, `area_at` agrees with the points' own density, and `E[1 / pdf]` seen from a
    /// point above it is the solid angle it subtends then (not at the frame's time).
    #[test]
    fn a_moving_light_is_sampled_where_it_is_at_the_time() {
        let square = |x: f32, s: f32| {
            let p = |u: f32, v: f32| Vec3::new(x + s * u, s * v, 0.0);
            vec![[p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0)], [p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)]]
        };
        let keys = vec![square(0.0, 1.0), square(1.0, 1.0), square(3.0, 2.0)];
        let times = ShutterTimes { open: 0.0, close: 1.0, segments: 2 };
        let e = AreaEmitter::moving(0, Vec3::ONE, &keys[0], times, vec![4, 9], keys.clone()).unwrap();
        assert_eq!(e.area_at(9, 0.0), 1.0, "at the first key, as a still unit square");
        let n = 1u32 << 14;
        for t in [0.25f32, 0.75, 1.0] {
            // The square at time t: its corner x and side.
            let (x, side) = if t <= 0.5 { (2.0 * t, 1.0) } else { (1.0 + 4.0 * (t - 0.5), 1.0 + 2.0 * (t - 0.5)) };
            let centre = Vec3::new(x + side / 2.0, side / 2.0, 2.0);
            let mut omega = 0.0f64;
            for i in 0..n {
                let (u, v) = sample_2d(9, i, PathKey::ROOT, Dimension::Light(0));
                let p = e.sample(u, v, t);
                let q = p.position;
                assert!(q.x >= x - 1e-5 && q.x <= x + side + 1e-5 && q.y >= -1e-5 && q.y <= side + 1e-5, "{q} at {t}");
                assert_eq!(p.normal, Vec3::Z);
                let prim = if (q.x - x) >= q.y { 4 } else { 9 };
                assert!((e.area_at(prim, t) - p.area).abs() <= 1e-6 * p.area, "{t}: {} {}", e.area_at(prim, t), p.area);
                let to = centre - q;
                let d = to.length();
                omega += 1.0 / f64::from(AreaEmitter::pdf_solid_angle(p.area, d, p.normal.dot(to / d)));
            }
            omega /= f64::from(n);
            let s = f64::from(side);
            let exact = 4.0 * (s * s / (s * s + 16.0)).asin();
            assert!((omega - exact).abs() < 1e-3 * exact, "t {t}: {omega} against {exact}");
        }
    }

    #[test]
    fn a_light_without_area_is_refused() {
        assert!(AreaEmitter::new(0, Vec3::ONE, &[[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]]).is_none());
        assert!(AreaEmitter::new(0, Vec3::ONE, &[]).is_none());
    }
}
