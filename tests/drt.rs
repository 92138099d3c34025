//! The distribution effects, one analytic or exact check each: area-light irradiance against the form factor,
//! one-sided emitters, emitters that never shadow themselves, a glossy lobe's albedo, multiple importance
//! sampling counting every emitter once, rough glass conserving energy, the scene format's new keys and its
//! errors, and the render plan as the command line prints and writes it.

mod common;

use common::*;
use glam::Vec3;
use raystream::generate::PacketShape;
use raystream::plan::RenderPlan;
use raystream::policy::Policy;
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::scene::{AreaLight, Dielectric, Glossy, Light, Material, SamplerKind, Scene};
use raystream::stream::RayType;

fn render(scene: &Scene) -> RenderOutput {
    let opts = RenderOptions { packet: PacketShape::new(4, 4).unwrap(), threads: 1, ..RenderOptions::default() };
    Renderer::new(scene).unwrap().render(&Policy::RayType, &opts).unwrap()
}

/// Adds the quad `corners` (in order around its edge, emitting towards `(b - a) x (c - a)`) as an area light.
fn add_quad_light(scene: &mut Scene, corners: [Vec3; 4], radiance: f32) -> u32 {
    let m = add_material(scene, "lamp", Material::emitter(Vec3::splat(radiance)));
    add_quad(scene, corners, m);
    scene.lights.push(Light::Area(AreaLight { material: m }));
    m
}

fn floor(scene: &mut Scene, material: u32) {
    let (a, b) = (-5.0, 5.0);
    add_quad(scene, [Vec3::new(a, 0.0, a), Vec3::new(a, 0.0, b), Vec3::new(b, 0.0, b), Vec3::new(b, 0.0, a)], material);
}

/// A one-pixel camera looking straight down at the origin from `height`, with a field of view so narrow that the
/// pixel sees one point.
fn looking_down(height: f32) -> Scene {
    let mut s = empty_scene(Vec3::new(0.0, height, 0.0), Vec3::ZERO, 1, 1);
    s.camera.up = Vec3::Z;
    s.camera.fov_y = 0.01;
    s
}

/// A diffuse point under a Lambertian area light of radiance `L` has radiance `kd L F`, `F` the point-to-area form
/// factor (drt-notes section 4): a 2x2 square 1 above the point's centre, `F = 0.554126`, and a 1x2 rectangle 1.5
/// above it with the point under a corner, `F = 0.122360` (Siegel and Howell).
#[test]
fn area_light_irradiance_matches_the_form_factor() {
    let square =
        [Vec3::new(-1.0, 1.0, -1.0), Vec3::new(1.0, 1.0, -1.0), Vec3::new(1.0, 1.0, 1.0), Vec3::new(-1.0, 1.0, 1.0)];
    let corner =
        [Vec3::new(0.0, 1.5, 0.0), Vec3::new(1.0, 1.5, 0.0), Vec3::new(1.0, 1.5, 2.0), Vec3::new(0.0, 1.5, 2.0)];
    for (light, form_factor) in [(square, 0.554126f32), (corner, 0.122360)] {
        for (spp, light_samples) in [(4096, 1), (1024, 4)] {
            let mut s = looking_down(0.5);
            let m = add_material(&mut s, "white", diffuse(0.5));
            floor(&mut s, m);
            add_quad_light(&mut s, light, 3.0);
            s.image.spp = spp;
            s.tree.light_samples = light_samples;
            let out = render(&s);
            let expected = 0.5 * 3.0 * form_factor;
            let got = out.image.pixel(0, 0).x;
            assert!(
                (got - expected).abs() < 2e-3 * expected,
                "F {form_factor}, {spp} spp x {light_samples}: {got} against {expected}"
            );
            let shadows = out.stats.by_type()[RayType::AreaShadow.index()];
            assert_eq!((shadows.rays, shadows.hits), (u64::from(spp * light_samples), 0));
        }
    }
}

/// An emitter is seen, and lights, only from its front.
#[test]
fn emitters_emit_from_their_front_only() {
    let panel =
        [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0)];
    for (z, expected) in [(3.0, 2.0), (-3.0, 0.0)] {
        let mut s = empty_scene(Vec3::new(0.0, 0.0, z), Vec3::ZERO, 3, 3);
        s.camera.fov_y = 5.0;
        add_quad_light(&mut s, panel, 2.0);
        assert_eq!(render(&s).image.pixel(1, 1), Vec3::splat(expected), "seen from z = {z}");
    }
    // A floor under a panel that faces up gets nothing; under one that faces down, light.
    for (facing_down, lit) in [(false, false), (true, true)] {
        let mut s = looking_down(0.5);
        let m = add_material(&mut s, "white", diffuse(0.5));
        floor(&mut s, m);
        let mut quad = [
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(1.0, 1.0, -1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(-1.0, 1.0, 1.0),
        ];
        if !facing_down {
            quad.reverse();
        }
        add_quad_light(&mut s, quad, 2.0);
        s.image.spp = 4;
        assert_eq!(render(&s).image.pixel(0, 0).x > 0.0, lit, "panel facing down: {facing_down}");
    }
}

/// Shadow rays to an area light end just off its surface, so the emitter's own triangles never occlude it, even
/// for receivers that see it at grazing angles: a floor lit by a wall-mounted panel has no occluded shadow ray.
#[test]
fn shadow_rays_never_end_on_their_own_emitter() {
    let mut s = empty_scene(Vec3::new(2.0, 3.0, 0.0), Vec3::new(1.5, 0.0, 0.0), 48, 48);
    s.camera.up = Vec3::X;
    s.camera.fov_y = 80.0;
    let m = add_material(&mut s, "white", diffuse(0.8));
    add_quad(
        &mut s,
        [Vec3::new(0.0, 0.0, -4.0), Vec3::new(0.0, 0.0, 4.0), Vec3::new(6.0, 0.0, 4.0), Vec3::new(6.0, 0.0, -4.0)],
        m,
    );
    // A panel in the plane x = 0, from just above the floor to 1 up, facing +x: the floor near it sees it edge on.
    let panel =
        [Vec3::new(0.0, 0.01, 3.0), Vec3::new(0.0, 0.01, -3.0), Vec3::new(0.0, 1.0, -3.0), Vec3::new(0.0, 1.0, 3.0)];
    add_quad_light(&mut s, panel, 1.0);
    s.image.spp = 8;
    s.tree.light_samples = 4;
    let out = render(&s);
    let shadows = out.stats.by_type()[RayType::AreaShadow.index()];
    assert!(shadows.rays > 40_000, "{} shadow rays", shadows.rays);
    assert_eq!(shadows.hits, 0, "{} of {} shadow rays were occluded by their own light", shadows.hits, shadows.rays);
}

/// A glossy surface seen head on under a white sky reflects its albedo: the normalised Phong lobe's albedo at
/// normal incidence is `ks` (drt-notes, "Phong lobe energy").
#[test]
fn a_glossy_lobe_reflects_its_albedo_under_a_white_sky() {
    for (ns, children) in [(256.0, 1), (30.0, 4)] {
        let mut s = looking_down(1.0);
        s.background = Vec3::ONE;
        let m = add_material(
            &mut s,
            "gloss",
            Material::Glossy(Glossy { kd: Vec3::ZERO, ks: Vec3::splat(0.8), ns, emission: Vec3::ZERO }),
        );
        floor(&mut s, m);
        s.image.spp = 64;
        s.tree.glossy_samples = children;
        let got = render(&s).image.pixel(0, 0).x;
        // At ns = 30 the lobe's horizon clipping is below 1e-6; the rest is sampling error.
        assert!((got - 0.8).abs() < 2e-3, "ns {ns}, {children} children: {got}");
    }
}

/// The glossy reflection of an area light, estimated by light samples and by glossy children combined by the
/// balance heuristic, equals the children's estimate alone (the same emitter, not declared a light, is found
/// only by the children): multiple importance sampling counts the emitter once, at any branching.
#[test]
fn multiple_importance_sampling_counts_every_emitter_once() {
    let scene = |declared: bool, light_samples: u32, glossy_samples: u32| {
        let mut s = empty_scene(Vec3::new(0.0, 1.0, 3.0), Vec3::new(0.0, 0.0, -1.0), 24, 24);
        s.camera.fov_y = 60.0;
        let m = add_material(
            &mut s,
            "gloss",
            Material::Glossy(Glossy { kd: Vec3::ZERO, ks: Vec3::splat(0.7), ns: 30.0, emission: Vec3::ZERO }),
        );
        floor(&mut s, m);
        let panel = [
            Vec3::new(-1.0, 1.2, -2.5),
            Vec3::new(1.0, 1.2, -2.5),
            Vec3::new(1.0, 1.2, -1.5),
            Vec3::new(-1.0, 1.2, -1.5),
        ];
        add_quad_light(&mut s, panel, 4.0);
        if !declared {
            s.lights.clear();
        }
        s.image.spp = 64;
        s.tree.light_samples = light_samples;
        s.tree.glossy_samples = glossy_samples;
        s
    };
    let total = |s: &Scene| render(s).image.rgb.iter().map(|&c| f64::from(c)).sum::<f64>();
    let lobe_only = total(&scene(false, 1, 1));
    let both = total(&scene(true, 1, 1));
    let branched = total(&scene(true, 4, 2));
    assert!(lobe_only > 10.0, "the light's reflection is in view: {lobe_only}");
    assert!((both - lobe_only).abs() < 0.02 * lobe_only, "MIS {both} against the lobe alone {lobe_only}");
    assert!((branched - both).abs() < 0.01 * both, "4 light samples, 2 children: {branched} against {both}");
}

/// A rough glass ball in a white furnace: no pixel gains energy on average, and the loss is only what single
/// scattering off microfacets loses (a few per cent at this roughness); almost-smooth glass matches smooth glass.
#[test]
fn rough_glass_in_a_white_furnace_conserves_energy() {
    let furnace = |roughness: f32| {
        let mut s = empty_scene(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 16, 16);
        s.camera.fov_y = 30.0;
        s.background = Vec3::ONE;
        s.tree.cutoff = 1e-4;
        let g =
            add_material(&mut s, "glass", Material::Dielectric(Dielectric { ior: 1.5, tint: Vec3::ONE, roughness }));
        s.geometry.append(&raystream::scene::shapes::icosphere(Vec3::ZERO, 1.0, 3), |_| g);
        s.image.spp = 16;
        let out = render(&s);
        // The ball fills the middle of the view: average the central 8x8 pixels.
        let mut sum = 0.0;
        for y in 4..12 {
            for x in 4..12 {
                sum += f64::from(out.image.pixel(x, y).x);
            }
        }
        (sum / 64.0, out)
    };
    let (smooth, _) = furnace(0.0);
    assert!((smooth - 1.0).abs() < 1e-3, "smooth glass: {smooth}");
    let (rough, out) = furnace(0.3);
    assert!(rough > 0.9 && rough < 1.01, "rough glass: {rough}");
    let types = out.stats.by_type();
    assert!(types[RayType::GlossyRefraction.index()].rays > 0 && types[RayType::Refraction.index()].rays == 0);
    let (nearly_smooth, _) = furnace(0.01);
    assert!((nearly_smooth - smooth).abs() < 0.01, "roughness 0.01: {nearly_smooth} against smooth {smooth}");
}

/// The scene format's distribution keys, read as documented, and the errors of its new tables at their lines.
#[test]
fn scene_files_declare_lights_glossy_materials_and_branching() {
    let dir = temp_dir("drt", "scene_files");
    let text = r#"
[camera]
eye = [0, 1, 4]
look_at = [0, 0.5, 0]
aperture = 0.1
focus_distance = 4

[render]
light_samples = 4
glossy_samples = 2

[[light]]
position = [0, 5, 0]
intensity = 10

[[light]]
type = "quad"
origin = [-0.5, 3, -0.5]
u = [1, 0, 0]
v = [0, 0, 1]
radiance = 5

[[light]]
type = "triangle"
corners = [[0, 3, 0], [1, 3, 0], [0, 3, 1]]
radiance = [1, 2, 3]

[[light]]
type = "sphere"
center = [2, 2, 0]
radius = 0.25
radiance = 4
subdivisions = 1

[materials.brushed]
type = "glossy"
kd = 0.2
ks = 0.6
ns = 256

[materials.frosted]
type = "dielectric"
roughness = 0.2

[materials.lamp]
type = "diffuse"
kd = 0
emission = 7

[[quad]]
origin = [-5, 0, 5]
u = [10, 0, 0]
v = [0, 0, -10]
material = "brushed"

[[sphere]]
center = [0, 0.5, 0]
radius = 0.5
subdivisions = 1
material = "frosted"

[[box]]
center = [1, 0.1, 1]
size = 0.2
material = "lamp"
"#;
    let path = write(&dir, "drt.toml", text);
    let s = raystream::scene::load_scene(&path).unwrap();
    assert_eq!((s.camera.aperture, s.camera.focus_distance), (0.1, 4.0));
    assert_eq!((s.tree.light_samples, s.tree.glossy_samples), (4, 2));
    assert_eq!(s.image.spp, 16, "no spp, distribution effects: 16");
    assert_eq!(s.lights.len(), 5, "{:?}", s.lights);
    assert!(matches!(&s.lights[0], Light::Point(p) if p.intensity == Vec3::splat(10.0)));
    // The three area lights' materials, then the emissive box's.
    let names: Vec<&str> = s.lights[1..]
        .iter()
        .map(|l| match l {
            Light::Area(a) => s.materials[a.material as usize].name.as_str(),
            Light::Point(_) => "point",
        })
        .collect();
    assert_eq!(names, ["light 2", "light 3", "light 4", "lamp"]);
    let emission = |name: &str| s.materials.iter().find(|m| m.name == name).unwrap().material.emission();
    assert_eq!((emission("light 2"), emission("light 3")), (Vec3::splat(5.0), Vec3::new(1.0, 2.0, 3.0)));
    // Light geometry comes after every shape: quad 2 + sphere 80 + box 12, then 2 + 1 + 80.
    assert_eq!(s.geometry.len(), 2 + 80 + 12 + 2 + 1 + 80);
    let light2 = s.materials.iter().position(|m| m.name == "light 2").unwrap() as u32;
    assert_eq!(&s.geometry.material_of[94..96], &[light2, light2]);
    assert!(matches!(s.materials[0].material, Material::Glossy(Glossy { ns, .. }) if ns == 256.0));
    assert!(matches!(s.materials[1].material, Material::Dielectric(Dielectric { roughness, .. }) if roughness == 0.2));
    let plan = RenderPlan::new(&s);
    assert_eq!(plan.queues, ["shadow", "area-shadow", "glossy-reflection", "glossy-refraction"]);
    assert_eq!(plan.dimensions, ["pixel", "lens", "light 1", "light 2", "light 3", "light 4", "bounce"]);

    // A Whitted scene without spp keeps 1.
    let whitted = text.replace("aperture = 0.1", "").replace("type = \"glossy\"", "type = \"phong\"");
    let whitted = whitted.split("[[light]]\ntype = \"quad\"").next().unwrap().to_string()
        + "[materials.glass]\ntype = \"dielectric\"\n[[sphere]]\ncenter = [0, 0.5, 0]\nradius = 0.5\nmaterial = \"glass\"\n";
    let whitted = whitted.replace("[render]\nlight_samples = 4\nglossy_samples = 2\n", "");
    let s = raystream::scene::load_scene(&write(&dir, "whitted.toml", &whitted)).unwrap();
    assert_eq!(s.image.spp, 1);

    for (snippet, says) in [
        (
            "[[light]]\ntype = \"spot\"\nposition = [0, 1, 0]\n",
            "2: unknown light type `spot`: expected point, quad, triangle or sphere",
        ),
        (
            "[[light]]\ntype = \"quad\"\norigin = [0, 1, 0]\nu = [1, 0, 0]\nradiance = 1\n",
            "1: a `quad` light needs `v`",
        ),
        (
            "[[light]]\nposition = [0, 1, 0]\nintensity = 1\nradiance = 2\n",
            "4: key `radiance` does not apply to a `point` light",
        ),
        (
            "[[light]]\ntype = \"quad\"\norigin = [0, 1, 0]\nu = [1, 0, 0]\nv = [2, 0, 0]\nradiance = 1\n",
            "1: light edges u and v are parallel or zero",
        ),
        (
            "[[light]]\ntype = \"triangle\"\ncorners = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]\nradiance = 1\n",
            "1: light corners are collinear",
        ),
        (
            "[[light]]\ntype = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nradiance = 1\nsubdivisions = 9\n",
            "6: subdivisions must be 0..=7",
        ),
        ("[render]\nlight_samples = 0\n", "2: light_samples 0 is out of range: it must be 1..=256"),
        ("[render]\nglossy_samples = 257\n", "2: glossy_samples 257 is out of range: it must be 1..=256"),
        (
            "[materials.g]\ntype = \"dielectric\"\nroughness = 1.5\n",
            "3: roughness 1.5 is out of range: it must be in [0, 1]",
        ),
        ("[materials.g]\ntype = \"glossy\"\nkr = 0.5\n", "3: key `kr` does not apply to a `glossy` material"),
    ] {
        let text = format!("{snippet}[[quad]]\norigin = [0, 0, 0]\nu = [1, 0, 0]\nv = [0, 0, 1]\n");
        let path = write(&dir, "bad.toml", &text);
        let err = raystream::scene::load_scene(&path).unwrap_err().to_string();
        assert!(err.contains(&format!("bad.toml:{says}")), "{snippet}: {err}");
    }
}

/// MTL `Ke` makes faces an area light; `reflection = "glossy"` turns `illum 3` materials into glossy lobes of
/// exponent `Ns` (what conference-drt.toml does to the conference room), and leaves other materials alone.
#[test]
fn mtl_emission_lights_and_mtl_reflections_can_be_glossy() {
    let dir = temp_dir("drt", "mtl");
    write(&dir, "m.mtl", "newmtl shiny\nKd 0.1 0.1 0.1\nKs 0.25 0.25 0.25\nNs 256\nillum 3\n\nnewmtl matte\nKd 0.5 0.5 0.5\nillum 2\n\nnewmtl lamp\nKd 0 0 0\nKe 4 4 4\n");
    write(&dir, "m.obj", "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 1 0\nv 1 1 0\nv 0 2 0\nusemtl shiny\nf 1 2 3\nusemtl matte\nf 1 3 4\nusemtl lamp\nf 4 5 6\n");
    for (reflection, glossy) in [("", false), ("reflection = \"mirror\"\n", false), ("reflection = \"glossy\"\n", true)]
    {
        let text = format!("[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\n[[mesh]]\npath = \"m.obj\"\n{reflection}");
        let s = raystream::scene::load_scene(&write(&dir, "s.toml", &text)).unwrap();
        let shiny = &s.materials.iter().find(|m| m.name == "shiny").unwrap().material;
        match shiny {
            Material::Glossy(g) => {
                assert!(glossy);
                assert_eq!((g.kd, g.ks, g.ns), (Vec3::splat(0.1), Vec3::splat(0.25), 256.0));
            }
            Material::Phong(p) => assert!(!glossy && p.kr == Vec3::splat(0.25)),
            other => panic!("{other:?}"),
        }
        assert!(matches!(s.materials.iter().find(|m| m.name == "matte").unwrap().material, Material::Phong(_)));
        let lamp = s.materials.iter().position(|m| m.name == "lamp").unwrap() as u32;
        assert_eq!(s.lights, [Light::Area(AreaLight { material: lamp })]);
        assert_eq!(s.image.spp, 16, "an area light is sampled");
    }
    let text = "[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\n[[mesh]]\npath = \"m.obj\"\nreflection = \"fuzzy\"\n";
    let err = raystream::scene::load_scene(&write(&dir, "s.toml", text)).unwrap_err().to_string();
    assert!(err.ends_with("s.toml:6: unknown reflection `fuzzy`: expected mirror or glossy"), "{err}");
}

/// A scene built in code with an area light naming a material that emits nothing is refused before rendering.
#[test]
fn area_lights_that_cannot_be_sampled_are_refused() {
    let mut s = looking_down(1.0);
    let m = add_material(&mut s, "white", diffuse(0.5));
    floor(&mut s, m);
    s.lights.push(Light::Area(AreaLight { material: m }));
    let err = Renderer::new(&s).err().expect("refused").to_string();
    assert!(err.contains("area light 0: material `white` emits nothing"), "{err}");
    s.lights = vec![Light::Area(AreaLight { material: 7 })];
    let err = Renderer::new(&s).err().expect("refused").to_string();
    assert!(err.contains("area light 0 names material 7, which does not exist"), "{err}");
}

/// `raystream render` prints the plan before rendering and writes it into the JSON statistics, with the new ray
/// types' records.
#[test]
fn the_command_line_prints_and_records_the_plan() {
    let dir = temp_dir("drt", "cli");
    let scene = write(
        &dir,
        "s.toml",
        "[camera]\neye = [0, 1, 4]\nlook_at = [0, 0, 0]\n[image]\nwidth = 16\nheight = 12\nspp = 2\n\
         [[light]]\ntype = \"quad\"\norigin = [-0.5, 2, -0.5]\nu = [1, 0, 0]\nv = [0, 0, 1]\nradiance = 5\n\
         [materials.g]\ntype = \"glossy\"\nkd = 0.3\nks = 0.5\nns = 64\n\
         [[quad]]\norigin = [-5, 0, 5]\nu = [10, 0, 0]\nv = [0, 0, -10]\nmaterial = \"g\"\n",
    );
    let (image, stats) = (dir.join("out.png"), dir.join("stats.json"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["render", scene.to_str().unwrap(), "-o", image.to_str().unwrap(), "--stats", stats.to_str().unwrap()])
        .args(["--threads", "1", "--layout", "samples", "--packet", "2x1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        stdout.contains(
            "plan   effects on: soft shadows, glossy reflection, antialiasing; off: depth of field, glossy \
             refraction, mirror reflection, refraction, motion blur\n"
        ),
        "{stdout}"
    );
    assert!(stdout.contains("plan   sampled: 2 spp, dimensions pixel, light 0, bounce;"), "{stdout}");
    assert!(stdout.contains("packet 2x1 samples"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(json["layout"], "samples");
    assert_eq!(json["plan"]["queues"], serde_json::json!(["area-shadow", "glossy-reflection"]));
    assert_eq!(json["plan"]["effects"]["soft_shadows"], true);
    let records = json["stats"]["records"].as_array().unwrap();
    let rays = |kind: &str| -> u64 {
        records.iter().filter(|r| r["ray_type"] == kind).map(|r| r["rays"].as_u64().unwrap()).sum()
    };
    assert_eq!(rays("primary"), 16 * 12 * 2);
    assert!(rays("area-shadow") > 0 && rays("glossy-reflection") > 0);
    assert_eq!(rays("shadow") + rays("reflection") + rays("refraction"), 0);
}

/// The sampler comes from the scene's `[image] sampler` key or `render --sampler` (which wins); the summary and the
/// JSON statistics name it; a bad value is one error line naming the file and line, or the flag, before any work.
#[test]
fn the_sampler_is_chosen_by_the_scene_or_the_command_line() {
    let dir = temp_dir("drt", "sampler");
    let scene = |sampler: &str| {
        format!(
            "[camera]\neye = [0, 1, 4]\nlook_at = [0, 0, 0]\n[image]\nwidth = 8\nheight = 6\nspp = 3\n\
             sampler = \"{sampler}\"\n[[quad]]\norigin = [-5, 0, 5]\nu = [10, 0, 0]\nv = [0, 0, -10]\n"
        )
    };
    let good = write(&dir, "good.toml", &scene("stratified"));
    assert_eq!(raystream::scene::load_scene(&good).unwrap().image.sampler, SamplerKind::Stratified);
    let bad = write(&dir, "bad.toml", &scene("halton"));
    let err = raystream::scene::load_scene(&bad).err().unwrap().to_string();
    assert!(
        err.ends_with("bad.toml:8: unknown sampler 'halton' (expected sobol, stratified or independent)")
            && !err.contains('\n'),
        "{err}"
    );
    let run = |scene: &std::path::Path, extra: &[&str]| {
        let (image, stats) = (dir.join("out.png"), dir.join("stats.json"));
        let _ = std::fs::remove_file(&image);
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_raystream"))
            .args(["render", scene.to_str().unwrap(), "-o", image.to_str().unwrap(), "--stats"])
            .args([stats.to_str().unwrap(), "--threads", "1"])
            .args(extra)
            .output()
            .unwrap();
        let json = std::fs::read_to_string(&stats).ok().map(|t| serde_json::from_str::<serde_json::Value>(&t).unwrap());
        (out, json, image.exists())
    };
    for (extra, name) in [(&[][..], "stratified-interleaved-2"), (&["--sampler", "independent"][..], "independent-1")] {
        let (out, json, _) = run(&good, extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8(out.stdout).unwrap();
        assert!(stdout.contains(&format!("8x6 at 3 spp, sampler {name}\n")), "{stdout}");
        assert_eq!(json.unwrap()["sampler"], name);
    }
    let _ = std::fs::remove_file(dir.join("stats.json"));
    for (scene, extra, needle) in [
        (&bad, &[][..], "bad.toml:8: unknown sampler 'halton'"),
        (&good, &["--sampler", "sobel"][..], "invalid value 'sobel' for '--sampler"),
    ] {
        let (out, json, image) = run(scene, extra);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
        assert!(!out.status.success() && errors.len() == 1 && errors[0].contains(needle), "{stderr}");
        assert!(json.is_none() && !image && out.stdout.is_empty(), "work was done: {stderr}");
    }
}

/// The mixed scene with every distribution effect on: a thin lens, a quad area light beside the point lights, the
/// wall glossy (Phong lobe, exponent 64), the inner glass sphere frosted, two light samples and two glossy
/// children per hit.
fn drt_scene(width: u32, height: u32, spp: u32) -> Scene {
    let mut s = mixed_scene(width, height);
    s.camera.aperture = 0.25;
    s.camera.focus_distance = 6.0;
    s.image.spp = spp;
    s.tree.max_depth = 5;
    s.tree.light_samples = 2;
    s.tree.glossy_samples = 2;
    let wall = s.materials.iter().position(|m| m.name == "wall").unwrap();
    s.materials[wall].material =
        Material::Glossy(Glossy { kd: Vec3::splat(0.3), ks: Vec3::splat(0.5), ns: 64.0, emission: Vec3::ZERO });
    let inner = s.materials.iter().position(|m| m.name == "inner glass").unwrap();
    s.materials[inner].material =
        Material::Dielectric(Dielectric { roughness: 0.3, ..Dielectric::smooth(1.9, Vec3::ONE) });
    let panel =
        [Vec3::new(-1.0, 3.5, -1.0), Vec3::new(1.0, 3.5, -1.0), Vec3::new(1.0, 3.5, 1.0), Vec3::new(-1.0, 3.5, 1.0)];
    add_quad_light(&mut s, panel, 4.0);
    s
}

fn bits(rgb: &[f32]) -> Vec<u32> {
    rgb.iter().map(|v| v.to_bits()).collect()
}

/// With every distribution effect on, the image is the same bit for bit whatever the policy, packet size and
/// layout, thread count, tile size and queue capacity, and the rays in flight stay within the stated bound; with
/// every sampler (the others on a third of the cases, for time), each giving its own image.
#[test]
fn distribution_images_are_identical_across_policies_packets_layouts_threads_and_tiles() {
    let mut images = Vec::new();
    for kind in SamplerKind::ALL {
        let mut scene = drt_scene(24, 20, 4);
        scene.image.sampler = kind;
        images.push(identical_across_schedules(&scene, if kind == SamplerKind::default() { 1 } else { 3 }));
    }
    assert!(images[0] != images[1] && images[1] != images[2] && images[0] != images[2], "the samplers agree");
}

/// Renders `scene` with every `step`-th schedule of the test above; checks they agree bit for bit and the rays in
/// flight stay within the bound, and returns the image's bits.
fn identical_across_schedules(scene: &Scene, step: usize) -> Vec<u32> {
    use raystream::generate::PacketLayout;
    let renderer = Renderer::new(scene).unwrap();
    let plan = renderer.plan();
    assert_eq!(
        plan.queues,
        ["shadow", "area-shadow", "reflection", "glossy-reflection", "refraction", "glossy-refraction"]
    );
    assert_eq!(plan.dimensions, ["pixel", "lens", "light 2", "bounce"]);
    let one =
        |packet: u32, threads: usize, layout: PacketLayout, tile_size: u32, queue_capacity: usize| RenderOptions {
            packet: PacketShape::new(packet, packet).unwrap(),
            threads,
            layout,
            tile_size,
            queue_capacity,
            ..RenderOptions::default()
        };
    let reference = renderer.render(&Policy::Single, &one(1, 1, PacketLayout::Pixels, 32, 1024)).unwrap();
    for kind in [RayType::AreaShadow, RayType::GlossyReflection, RayType::GlossyRefraction, RayType::Refraction] {
        assert!(reference.stats.by_type()[kind.index()].rays > 0, "no {} rays", kind.name());
    }
    let mut cases = Vec::new();
    for policy in Policy::ALL {
        for (packet, threads) in [(1, 2), (2, 1), (4, 2), (8, 1)] {
            for layout in [PacketLayout::Pixels, PacketLayout::Samples] {
                cases.push((policy, one(packet, threads, layout, 32, 1024)));
            }
        }
    }
    // Ragged tiles and small queues: batches cut mid-bounce, children of one ray split across batches.
    for (tile_size, queue_capacity) in [(7, 64), (13, 300), (24, 4096)] {
        cases.push((Policy::Runs, one(4, 2, PacketLayout::Samples, tile_size, queue_capacity)));
        cases.push((Policy::RayType, one(2, 1, PacketLayout::Pixels, tile_size, queue_capacity)));
    }
    let sampler = scene.image.sampler;
    for (policy, opts) in cases.iter().step_by(step) {
        let out = renderer.render(policy, opts).unwrap();
        assert!(bits(&out.image.rgb) == bits(&reference.image.rgb), "image differs: {sampler}, {policy:?}, {opts:?}");
        assert_eq!(out.stats.total_rays(), reference.stats.total_rays(), "{sampler}, {policy:?}, {opts:?}");
        let bound = renderer.in_flight_bound(opts) as u64;
        assert!(out.stats.peak_rays_in_flight <= bound, "{} > {bound}: {opts:?}", out.stats.peak_rays_in_flight);
    }
    bits(&reference.image.rgb)
}

/// Rendering sample ranges on their own and merging them gives the whole render bit for bit with every
/// distribution effect on and every sampler (6 spp: a count the stratified sampler cannot square): no sample
/// value depends on which samples a part renders.
#[test]
fn distribution_sample_ranges_merge_to_the_whole_render() {
    use raystream::split::{Chunk, FilmSums, Region, SampleRange};
    for kind in SamplerKind::ALL {
        let mut scene = drt_scene(20, 14, 6);
        scene.image.sampler = kind;
        let renderer = Renderer::new(&scene).unwrap();
        let opts = RenderOptions { threads: 2, ..RenderOptions::default() };
        let whole = renderer.render(&Policy::RayType, &opts).unwrap().image;
        let mut merged = FilmSums::new(20, 14, Region::full(20, 14));
        for (s0, s1) in [(3, 6), (0, 1), (1, 3)] {
            let chunk = Chunk { region: Region::full(20, 14), samples: SampleRange::new(s0, s1).unwrap() };
            merged.add(&renderer.render_chunks(&Policy::Runs, &opts, &[chunk]).unwrap().sums).unwrap();
        }
        assert_eq!(bits(&merged.resolve().rgb), bits(&whole.rgb), "{kind}");
    }
}

/// The bound on rays in flight counts the branching: a deep scene whose every hit sends `glossy_samples`
/// glossy children (and `light_samples` shadow rays per light, traced whenever their queue fills) stays within `(max_depth + 1) * queues * capacity`
/// while filling it well beyond what one queue per depth could hold.
#[test]
fn rays_in_flight_stay_within_the_bound_with_branching() {
    let mut s = empty_scene(Vec3::new(0.3, 0.2, 0.0), Vec3::new(0.0, 0.0, -1.0), 16, 16);
    let lobe =
        Material::Glossy(Glossy { kd: Vec3::splat(0.1), ks: Vec3::splat(0.85), ns: 2000.0, emission: Vec3::ZERO });
    let m = add_material(&mut s, "brushed", lobe);
    let wall =
        |z: f32| [Vec3::new(-9.0, -9.0, z), Vec3::new(9.0, -9.0, z), Vec3::new(9.0, 9.0, z), Vec3::new(-9.0, 9.0, z)];
    add_quad(&mut s, wall(-2.0), m);
    let mut back = wall(2.0);
    back.reverse();
    add_quad(&mut s, back, m);
    let panel =
        [Vec3::new(-0.5, 1.5, -0.5), Vec3::new(0.5, 1.5, -0.5), Vec3::new(0.5, 1.5, 0.5), Vec3::new(-0.5, 1.5, 0.5)];
    add_quad_light(&mut s, panel, 2.0);
    s.tree.max_depth = 6;
    s.tree.cutoff = 0.0;
    s.tree.glossy_samples = 3;
    s.tree.light_samples = 4;
    let renderer = Renderer::new(&s).unwrap();
    assert_eq!(renderer.plan().branching, 3, "glossy children per hit (shadow queues are traced when full)");
    for queue_capacity in [64, 256] {
        let packet = PacketShape::new(4, 4).unwrap();
        let opts = RenderOptions { queue_capacity, packet, tile_size: 16, threads: 1, ..RenderOptions::default() };
        let out = renderer.render(&Policy::RayType, &opts).unwrap();
        assert_eq!(out.stats.max_depth_reached(), Some(6));
        let bound = renderer.in_flight_bound(&opts);
        assert_eq!(bound, raystream::queue::QueueSet::bound(6, 2, queue_capacity));
        let peak = out.stats.peak_rays_in_flight as usize;
        assert!(peak <= bound && peak > 2 * queue_capacity, "peak {peak}, bound {bound}");
    }
}

/// The shipped distribution scenes, small: identical images whatever the policy, packet size and layout, and
/// thread count, with the effects their files describe on.
#[test]
fn shipped_distribution_scenes_are_identical_across_policies_packets_layouts_and_threads() {
    use raystream::generate::PacketLayout;
    for (file, on) in [
        ("poolhall.toml", &["depth of field", "soft shadows", "glossy reflection", "glossy refraction"][..]),
        ("rtrt.toml", &["soft shadows", "glossy reflection", "glossy refraction", "mirror reflection", "refraction"]),
    ] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(file);
        let mut scene = raystream::scene::load_scene(&path).unwrap();
        (scene.image.width, scene.image.height, scene.image.spp) = (20, 15, 4);
        let renderer = Renderer::new(&scene).unwrap();
        let effects = renderer.plan().effects.named();
        for name in on {
            assert!(effects.iter().any(|(n, o)| n == name && *o), "{file}: {name} is off");
        }
        let opts = |packet: u32, threads: usize, layout: PacketLayout| RenderOptions {
            packet: PacketShape::new(packet, packet).unwrap(),
            threads,
            layout,
            ..RenderOptions::default()
        };
        let reference = renderer.render(&Policy::Single, &opts(1, 1, PacketLayout::Pixels)).unwrap();
        for (policy, packet, threads, layout) in [
            (Policy::RayType, 8, 2, PacketLayout::Samples),
            (Policy::Runs, 4, 1, PacketLayout::Pixels),
            (Policy::RayType, 2, 2, PacketLayout::Pixels),
        ] {
            let out = renderer.render(&policy, &opts(packet, threads, layout)).unwrap();
            assert!(bits(&out.image.rgb) == bits(&reference.image.rgb), "{file}: {policy:?} {packet} {layout}");
        }
    }
}

/// An emitter seen in a perfect mirror has the mirror's `kr` times its radiance, and a perfect mirror sends one
/// reflection ray per hit however many glossy children the scene asks for.
#[test]
fn mirrors_reflect_emitters_with_one_ray_each() {
    let mut s = empty_scene(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 3, 3);
    s.camera.fov_y = 5.0;
    let m = add_material(&mut s, "mirror", mirror(0.5));
    add_quad(
        &mut s,
        [Vec3::new(-2.0, -2.0, 0.0), Vec3::new(2.0, -2.0, 0.0), Vec3::new(2.0, 2.0, 0.0), Vec3::new(-2.0, 2.0, 0.0)],
        m,
    );
    // Behind the camera, facing the mirror.
    add_quad_light(
        &mut s,
        [Vec3::new(-2.0, -2.0, 5.0), Vec3::new(-2.0, 2.0, 5.0), Vec3::new(2.0, 2.0, 5.0), Vec3::new(2.0, -2.0, 5.0)],
        2.0,
    );
    s.tree.glossy_samples = 4;
    let renderer = Renderer::new(&s).unwrap();
    assert_eq!(renderer.plan().branching, 1);
    assert_eq!(renderer.plan().queues, ["reflection"], "a mirror takes no direct light: no shadow queue");
    let out = render(&s);
    assert!(out.image.rgb.chunks(3).all(|p| p == [1.0, 1.0, 1.0]), "{:?}", out.image.rgb);
    let reflections = out.stats.by_type()[RayType::Reflection.index()];
    assert_eq!((reflections.rays, reflections.hits), (9, 9));
}

/// A bare OBJ gets 1 spp when it samples nothing and 16 when its `Ke` faces are area lights, as a scene file
/// without `spp` does.
#[test]
fn a_bare_obj_with_emissive_faces_is_sampled_at_16_spp() {
    let dir = temp_dir("drt", "bare-obj-spp");
    write(&dir, "m.mtl", "newmtl matte\nKd 0.5 0.5 0.5\nnewmtl lamp\nKd 0 0 0\nKe 4 4 4\n");
    let faces = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 2 0\nusemtl matte\nf 1 2 3\n";
    let plain = raystream::scene::load_scene(&write(&dir, "plain.obj", faces)).unwrap();
    assert_eq!((plain.image.spp, plain.lights.len()), (1, 1));
    let lit = raystream::scene::load_scene(&write(&dir, "lit.obj", &format!("{faces}usemtl lamp\nf 2 4 3\n"))).unwrap();
    assert_eq!((lit.image.spp, lit.lights.len()), (16, 2));
}
