//! The render plan: which effects a scene calls for, and so which sample dimensions, stages and queues a render
//! of it has.
//!
//! It is derived from the scene alone (its camera, lights, the materials its triangles use, its tree settings),
//! before any ray is traced, so that a disabled effect costs nothing: without depth of field no lens is sampled,
//! without area lights no light point is drawn, without dielectrics there is no refraction queue, a point light
//! gets one shadow ray and a perfect mirror one reflection ray, and without anything sampled the camera ray goes
//! through the pixel centre. `raystream render` prints it before rendering ([`RenderPlan::summary`]), the JSON
//! statistics carry it, and [`crate::render::Renderer::plan`] returns it.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::scene::{Light, Material, Scene};
use crate::stream::RayType;

/// The distribution and Whitted effects a scene calls for. An effect is on when something in the scene can
/// produce it: a lens wider than a pinhole, an area light some lit material can see, a material of the kind some
/// triangle uses (and, for the secondary rays, `max_depth > 0`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Effects {
    /// A thin lens (`aperture > 0`).
    pub depth_of_field: bool,
    /// Area lights, sampled by shadow rays.
    pub soft_shadows: bool,
    /// Glossy materials (or rough dielectrics), reflected with sampled glossy rays.
    pub glossy_reflection: bool,
    /// Rough dielectrics, transmitted with sampled glossy rays.
    pub glossy_refraction: bool,
    /// Perfect mirrors, Whitted's `kr` or smooth dielectrics: one reflection ray each.
    pub mirror_reflection: bool,
    /// Smooth dielectrics: one refraction ray each.
    pub refraction: bool,
    /// More than one sample per pixel (stratified sub-pixel positions).
    pub antialiasing: bool,
    /// Motion blur: the shutter is open and the camera or some geometry moves while it is, so each camera ray
    /// samples a time, is traced from the camera at that time, and its whole path meets the moving triangles as
    /// they are then.
    #[serde(default)]
    pub motion_blur: bool,
}

impl Effects {
    /// The effects of `scene` as it stands (its `spp` included).
    pub fn of(scene: &Scene) -> Effects {
        let mut used = vec![false; scene.materials.len()];
        for &m in &scene.geometry.material_of {
            if let Some(u) = used.get_mut(m as usize) {
                *u = true;
            }
        }
        let used: Vec<&Material> =
            scene.materials.iter().zip(&used).filter(|(_, &u)| u).map(|(m, _)| &m.material).collect();
        let secondary = scene.tree.max_depth > 0;
        let lit = used.iter().any(|m| takes_direct_light(m));
        let area = scene.lights.iter().any(|l| match l {
            Light::Area(a) => scene.materials.get(a.material as usize).is_some_and(|m| {
                m.material.emission() != glam::Vec3::ZERO && scene.geometry.material_of.contains(&a.material)
            }),
            Light::Point(_) => false,
        });
        let any = |f: fn(&Material) -> bool| used.iter().any(|m| f(m));
        Effects {
            depth_of_field: scene.camera.aperture > 0.0,
            soft_shadows: area && lit,
            glossy_reflection: secondary
                && any(|m| match m {
                    Material::Glossy(g) => g.ks != glam::Vec3::ZERO,
                    Material::Dielectric(d) => d.is_rough(),
                    _ => false,
                }),
            glossy_refraction: secondary && any(|m| matches!(m, Material::Dielectric(d) if d.is_rough())),
            mirror_reflection: secondary
                && any(|m| match m {
                    Material::Phong(p) => p.kr != glam::Vec3::ZERO,
                    Material::Mirror(_) => true,
                    Material::Dielectric(d) => !d.is_rough(),
                    Material::Glossy(_) => false,
                }),
            refraction: secondary && any(|m| matches!(m, Material::Dielectric(d) if !d.is_rough())),
            antialiasing: scene.image.spp > 1,
            motion_blur: scene.shutter_interval().is_some(),
        }
    }

    /// True when a distribution effect is on (anything but mirrors, refraction and antialiasing): what makes a scene
    /// file without `spp` render at [`crate::scene::file::DEFAULT_DISTRIBUTION_SPP`].
    pub fn samples_anything(&self) -> bool {
        self.depth_of_field || self.soft_shadows || self.glossy_reflection || self.glossy_refraction || self.motion_blur
    }

    /// Every effect with its name, in the order the plan prints them.
    pub fn named(&self) -> [(&'static str, bool); 8] {
        [
            ("depth of field", self.depth_of_field),
            ("soft shadows", self.soft_shadows),
            ("glossy reflection", self.glossy_reflection),
            ("glossy refraction", self.glossy_refraction),
            ("mirror reflection", self.mirror_reflection),
            ("refraction", self.refraction),
            ("antialiasing", self.antialiasing),
            ("motion blur", self.motion_blur),
        ]
    }
}

/// True for the materials whose hits send shadow rays: those with a diffuse or specular term towards lights.
pub(crate) fn takes_direct_light(m: &Material) -> bool {
    match m {
        Material::Phong(p) => p.kd != glam::Vec3::ZERO || p.ks != glam::Vec3::ZERO,
        Material::Glossy(g) => g.kd != glam::Vec3::ZERO || g.ks != glam::Vec3::ZERO,
        Material::Mirror(_) | Material::Dielectric(_) => false,
    }
}

/// What a render of one scene does: its effects, the sample dimensions drawn, the branching of its ray tree, and
/// the queues that exist.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RenderPlan {
    /// The effects on and off.
    pub effects: Effects,
    /// Samples per pixel.
    pub spp: u32,
    /// Point lights (one shadow ray each per lit hit).
    pub point_lights: u32,
    /// Area lights (`light_samples` shadow rays each per lit hit).
    pub area_lights: u32,
    /// Shadow rays per area light per lit hit (1 without area lights).
    pub light_samples: u32,
    /// Glossy children per glossy or rough-dielectric hit (1 without such materials).
    pub glossy_samples: u32,
    /// The sample dimensions drawn, by name: `pixel` (with `antialiasing`), `lens`, `light` (one per area light),
    /// `bounce` (glossy directions and microfacet normals), `time` (with `motion_blur`).
    pub dimensions: Vec<String>,
    /// The queued ray types that exist, in queue order (shadow types first at each depth).
    pub queues: Vec<String>,
    /// The most children one ray sends into one queue: batches taken from a queue hold at most
    /// `queue capacity / branching` rays, so their children fit the next depth's queues.
    pub branching: u32,
    /// Deepest bounce.
    pub max_depth: u32,
    /// Where the rays of a packet are known to share a point, which is what a common-origin shortcut of a kernel
    /// (one origin for the whole packet's slab and triangle setup) needs. No kernel reads it: the point form of the
    /// packets' interval test, the shortcut tried, did not pay (docs/kernels.md, "Common-origin packets"), and a
    /// kernel would find a shared origin in each packet's own data (bit for bit) rather than trust the plan.
    #[serde(default)]
    pub shared_points: SharedPoints,
}

/// Which ray kinds share a point across any packet of them: only then may a kernel take a common-origin shortcut.
/// A lens, or any area light, takes the shortcut away from the rays it concerns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SharedPoints {
    /// Camera rays all start at the eye: a pinhole camera (`aperture` 0) that does not move while the shutter is
    /// open.
    pub camera_origin: bool,
    /// Shadow rays all end at one point: the scene's lights are exactly one point light (traced from the light,
    /// they would share their origin).
    pub shadow_endpoint: bool,
}

impl RenderPlan {
    /// The plan for `scene`.
    pub fn new(scene: &Scene) -> RenderPlan {
        let effects = Effects::of(scene);
        let point_lights = scene.lights.iter().filter(|l| matches!(l, Light::Point(_))).count() as u32;
        let area_lights = scene.lights.len() as u32 - point_lights;
        let lit = scene
            .geometry
            .material_of
            .iter()
            .any(|&m| scene.materials.get(m as usize).is_some_and(|m| takes_direct_light(&m.material)));
        let glossy = effects.glossy_reflection || effects.glossy_refraction;
        let glossy_samples = if glossy { scene.tree.glossy_samples } else { 1 };
        let mut queues = Vec::new();
        if point_lights > 0 && lit {
            queues.push(RayType::Shadow);
        }
        if effects.soft_shadows {
            queues.push(RayType::AreaShadow);
        }
        for (on, kind) in [
            (effects.mirror_reflection, RayType::Reflection),
            (effects.glossy_reflection, RayType::GlossyReflection),
            (effects.refraction, RayType::Refraction),
            (effects.glossy_refraction, RayType::GlossyRefraction),
        ] {
            if on {
                queues.push(kind);
            }
        }
        let mut dimensions = Vec::new();
        if effects.antialiasing {
            dimensions.push("pixel".to_string());
        }
        if effects.depth_of_field {
            dimensions.push("lens".to_string());
        }
        if effects.soft_shadows {
            // Named by the light's index in the scene, the index its samples are keyed by.
            let area = scene.lights.iter().enumerate().filter(|(_, l)| matches!(l, Light::Area(_)));
            dimensions.extend(area.map(|(l, _)| format!("light {l}")));
        }
        if glossy {
            dimensions.push("bounce".to_string());
        }
        if effects.motion_blur {
            dimensions.push("time".to_string());
        }
        RenderPlan {
            effects,
            spp: scene.image.spp,
            point_lights,
            area_lights,
            light_samples: if effects.soft_shadows { scene.tree.light_samples } else { 1 },
            glossy_samples,
            dimensions,
            queues: queues.iter().map(|k| k.name().to_string()).collect(),
            branching: glossy_samples,
            max_depth: scene.tree.max_depth,
            shared_points: SharedPoints {
                camera_origin: !effects.depth_of_field && !scene.camera_motion.as_ref().is_some_and(|m| m.blurs()),
                shadow_endpoint: point_lights == 1 && area_lights == 0,
            },
        }
    }

    /// The queue capacity a render of this plan needs with camera packets of `packet_rays` rays: `base`, or more
    /// when a batch of one packet would not leave room in a queue for `branching` children of each of its rays
    /// (`glossy_samples` above `base / packet_rays`). The capacity never changes the image.
    pub fn queue_capacity(&self, base: usize, packet_rays: usize) -> usize {
        base.max((self.branching as usize).saturating_mul(packet_rays))
    }

    /// The queued ray types, as types.
    pub fn queue_types(&self) -> Vec<RayType> {
        RayType::ALL.into_iter().filter(|k| self.queues.iter().any(|q| q == k.name())).collect()
    }

    /// True when `kind` has a queue in this plan.
    pub fn has_queue(&self, kind: RayType) -> bool {
        self.queues.iter().any(|q| q == kind.name())
    }

    /// Two lines for the start of a render:
    /// `effects on: glossy reflection, soft shadows; off: depth of field, refraction` and what is sampled and
    /// queued.
    pub fn summary(&self) -> String {
        let list = |on: bool| {
            let names: Vec<&str> = self.effects.named().into_iter().filter(|(_, o)| *o == on).map(|(n, _)| n).collect();
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        };
        let mut s = format!("effects on: {}; off: {}\n", list(true), list(false));
        let _ = write!(s, "sampled: {} spp", self.spp);
        if self.dimensions.is_empty() {
            s.push_str(", nothing else (pixel centres)");
        } else {
            let _ = write!(s, ", dimensions {}", self.dimensions.join(", "));
        }
        if self.area_lights > 0 && self.effects.soft_shadows {
            let n = self.light_samples;
            let _ = write!(s, "; {n} shadow {} per area light", if n == 1 { "ray" } else { "rays" });
        }
        if self.effects.glossy_reflection || self.effects.glossy_refraction {
            let n = self.glossy_samples;
            let _ = write!(s, "; {n} glossy {} per hit", if n == 1 { "child" } else { "children" });
        }
        let queues = if self.queues.is_empty() { "none".to_string() } else { self.queues.join(", ") };
        let _ = write!(s, "; queues: {queues}");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{default_scene, AreaLight, Dielectric, Glossy, NamedMaterial};
    use glam::Vec3;

    #[test]
    fn the_whitted_scene_samples_nothing_and_has_no_glossy_queue() {
        let scene = default_scene();
        let plan = RenderPlan::new(&scene);
        assert_eq!(plan.queues, ["shadow", "reflection", "refraction"]);
        assert!(plan.dimensions.is_empty());
        assert_eq!((plan.light_samples, plan.glossy_samples, plan.branching), (1, 1, 1));
        assert!(!plan.effects.samples_anything());
        assert_eq!(plan.shared_points, SharedPoints { camera_origin: true, shadow_endpoint: true });
        assert_eq!(
            plan.summary().lines().next().unwrap(),
            "effects on: mirror reflection, refraction; off: depth of field, soft shadows, glossy reflection, \
             glossy refraction, antialiasing, motion blur"
        );
    }

    #[test]
    fn each_effect_turns_on_its_dimensions_and_queues() {
        let mut scene = default_scene();
        scene.camera.aperture = 0.1;
        scene.image.spp = 16;
        scene.tree.light_samples = 4;
        scene.tree.glossy_samples = 2;
        // Every material glossy or rough: the mirror and smooth-glass queues go.
        for m in &mut scene.materials {
            m.material = match &m.material {
                Material::Dielectric(d) => Material::Dielectric(Dielectric { roughness: 0.3, ..d.clone() }),
                _ => Material::Glossy(Glossy {
                    kd: Vec3::splat(0.3),
                    ks: Vec3::splat(0.5),
                    ns: 64.0,
                    emission: Vec3::ZERO,
                }),
            };
        }
        scene.materials.push(NamedMaterial { name: "lamp".into(), material: Material::emitter(Vec3::ONE) });
        let lamp = scene.materials.len() as u32 - 1;
        scene.geometry.material_of[0] = lamp;
        scene.lights.push(Light::Area(AreaLight { material: lamp }));
        let plan = RenderPlan::new(&scene);
        assert_eq!(plan.queues, ["shadow", "area-shadow", "glossy-reflection", "glossy-refraction"]);
        assert_eq!(plan.dimensions, ["pixel", "lens", "light 1", "bounce"]);
        assert_eq!((plan.light_samples, plan.glossy_samples, plan.branching), (4, 2, 2));
        // A lens spreads the camera rays' origins; an area light the shadow rays' ends.
        assert_eq!(plan.shared_points, SharedPoints { camera_origin: false, shadow_endpoint: false });
        assert!(plan.summary().starts_with(
            "effects on: depth of field, soft shadows, glossy reflection, glossy refraction, antialiasing; off: \
             mirror reflection, refraction, motion blur"
        ));
        // No secondary rays at depth 0.
        scene.tree.max_depth = 0;
        assert_eq!(RenderPlan::new(&scene).queues, ["shadow", "area-shadow"]);
    }

    #[test]
    fn a_camera_moving_over_the_open_shutter_spreads_the_camera_origins() {
        use crate::scene::motion::{CameraKey, CameraMotion, CameraPath};
        let mut scene = default_scene();
        let c = scene.camera.clone();
        let key = |time: f32, eye: Vec3| CameraKey { time, eye, look_at: c.look_at, up: c.up, fov_y: c.fov_y };
        let path = CameraPath::new(vec![key(0.0, c.eye), key(1.0, c.eye + Vec3::X)], true).unwrap();
        scene.camera_motion = Some(CameraMotion { path: path.clone(), open: 0.0, close: 0.5 });
        let plan = RenderPlan::new(&scene);
        assert!(plan.effects.motion_blur);
        assert_eq!(plan.shared_points, SharedPoints { camera_origin: false, shadow_endpoint: true });
        // A closed shutter: one eye again.
        scene.camera_motion = Some(CameraMotion { path, open: 0.0, close: 0.0 });
        assert!(RenderPlan::new(&scene).shared_points.camera_origin);
    }
}
