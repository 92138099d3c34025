//! Scene loading: shipped scenes, OBJ triangulation and materials, MTL mapping, transforms, shapes and framing.

mod common;

use std::path::{Path, PathBuf};

use common::write;

use glam::Vec3;
use raystream::scene::obj::load_obj;
use raystream::scene::{default_scene, load_scene, Material, Scene};

/// A fresh directory for `test`.
fn temp_dir(test: &str) -> PathBuf {
    common::temp_dir("scene-loading", test)
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn phong(m: &Material) -> &raystream::scene::Phong {
    match m {
        Material::Phong(p) => p,
        other => panic!("expected Phong, got {other:?}"),
    }
}

#[test]
fn default_scene_parses_with_lights_and_materials() {
    let scene = default_scene();
    assert_eq!((scene.image.width, scene.image.height), (640, 480));
    assert!(!scene.lights.is_empty());
    assert!(scene.materials.iter().any(|m| matches!(m.material, Material::Dielectric(_))));
    assert!(scene.materials.iter().any(|m| matches!(m.material, Material::Mirror(_))));
    assert!(!scene.geometry.is_empty());
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // Whitted's layout: both spheres in view, the glass one nearer the camera, the light above the floor.
    let (glass, mirror) = (Vec3::new(-0.55, 1.0, -2.6), Vec3::new(0.9, 1.1, -5.0));
    assert!(in_view(&scene, glass) && in_view(&scene, mirror));
    assert!((glass - scene.camera.eye).length() < (mirror - scene.camera.eye).length());
    assert!(scene.lights[0].as_point().unwrap().position.y > 0.0);
    // The embedded copy is the file in scenes/.
    assert_eq!(scene, load_scene(&repo().join("scenes/whitted.toml")).unwrap());
}

#[test]
fn shipped_scenes_parse() {
    let shared = repo().join("../shared/scenes");
    for entry in std::fs::read_dir(repo().join("scenes")).unwrap() {
        let path = entry.unwrap().path();
        // Scene files; folders beside them (scenes/poolhall/) hold their meshes.
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        if text.contains("../shared/") && !shared.exists() {
            println!("skipping {}: ../shared/scenes is absent", path.display());
            continue;
        }
        let scene = load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!scene.lights.is_empty(), "{}", path.display());
        assert!(scene.geometry.bounds().is_some());
    }
}

#[test]
fn glass_and_metal_has_nested_dielectrics_and_mirrors() {
    let scene = load_scene(&repo().join("scenes/glass_and_metal.toml")).unwrap();
    let iors: Vec<f32> = scene
        .materials
        .iter()
        .filter_map(|m| if let Material::Dielectric(d) = &m.material { Some(d.ior) } else { None })
        .collect();
    assert!(iors.len() >= 2 && iors.windows(2).any(|w| w[0] != w[1]), "{iors:?}");
    assert!(scene.materials.iter().filter(|m| matches!(m.material, Material::Mirror(_))).count() >= 1);
    assert!(scene.tree.max_depth > 10);
}

#[test]
fn polygons_fan_triangulate_in_face_order_across_groups_and_materials() {
    let dir = temp_dir("fan");
    write(&dir, "m.mtl", "newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n");
    let obj = "mtllib m.mtl\n\
               v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\nv 5 5 5\n\
               usemtl a\nf 1 2 3 4 5\n\
               g second\nusemtl b\nf 6 1 2\n\
               usemtl a\nf -6 -5 -4\n\
               o third\nf 2 3 4 5\n";
    let mesh = load_obj(&write(&dir, "fan.obj", obj)).unwrap();
    let g = &mesh.geometry;
    let corners = |i: usize| g.triangle(i).map(|p| p.to_array());
    let v = [[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.], [0., 2., 0.], [5., 5., 5.]];
    let expect = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [5, 0, 1], [0, 1, 2], [1, 2, 3], [1, 3, 4]];
    assert_eq!(g.len(), expect.len());
    for (i, tri) in expect.iter().enumerate() {
        assert_eq!(corners(i), tri.map(|k| v[k]), "triangle {i}");
    }
    let names: Vec<&str> = g.material_of.iter().map(|&m| mesh.materials[m as usize].name.as_str()).collect();
    assert_eq!(names, ["a", "a", "a", "b", "a", "a", "a"]);
    assert!(mesh.warnings.is_empty(), "{:?}", mesh.warnings);
}

#[test]
fn short_faces_and_polylines_are_dropped_with_warnings() {
    let dir = temp_dir("short");
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\nl 1 2 3\nf 1 2 3\n";
    let mesh = load_obj(&write(&dir, "s.obj", obj)).unwrap();
    assert_eq!(mesh.geometry.len(), 1);
    assert_eq!(mesh.warnings.len(), 2, "{:?}", mesh.warnings);
}

#[test]
fn mtl_statements_map_to_materials() {
    let dir = temp_dir("mtl");
    let mtl = "newmtl glossy\nKd 0.35 0.3 0.25\nKs 0.25 0.25 0.25\nNs 256\nillum 3\n\
               newmtl plain\nKd 0.5 0.5 0.5\nKs 0.1 0.1 0.1\nNs 8\nillum 2\n\
               newmtl glass\nNi 1.33\nTf 0.9 1 0.9\nillum 7\n\
               newmtl clear\nillum 4\n\
               newmtl lamp\nKd 0 0 0\nKe 5 4 3\n\
               newmtl ghost\nKd 1 1 1\nd 0.5\nillum 2\n\
               newmtl matte\nKd 0.2 0.2 0.2\nKs 1 1 1\nillum 1\n";
    write(&dir, "m.mtl", mtl);
    let mut obj = String::from("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n");
    for name in ["glossy", "plain", "glass", "clear", "lamp", "ghost", "matte"] {
        obj += &format!("usemtl {name}\nf 1 2 3\n");
    }
    let mesh = load_obj(&write(&dir, "m.obj", &obj)).unwrap();
    let get = |name: &str| &mesh.materials.iter().find(|m| m.name == name).unwrap().material;
    let glossy = phong(get("glossy"));
    assert_eq!((glossy.kd, glossy.ks, glossy.ns), (Vec3::new(0.35, 0.3, 0.25), Vec3::splat(0.25), 256.0));
    assert_eq!(glossy.kr, Vec3::splat(0.25));
    let plain = phong(get("plain"));
    assert_eq!((plain.ks, plain.ns, plain.kr), (Vec3::splat(0.1), 8.0, Vec3::ZERO));
    let Material::Dielectric(glass) = get("glass") else { panic!("glass is not a dielectric") };
    assert_eq!((glass.ior, glass.tint), (1.33, Vec3::new(0.9, 1.0, 0.9)));
    let Material::Dielectric(clear) = get("clear") else { panic!("clear is not a dielectric") };
    assert_eq!((clear.ior, clear.tint), (1.5, Vec3::ONE));
    assert_eq!(phong(get("lamp")).emission, Vec3::new(5.0, 4.0, 3.0));
    assert_eq!(phong(get("matte")).ks, Vec3::ZERO);
    // d < 1 without a transparent illum model: opaque, with a warning naming the material.
    assert_eq!(phong(get("ghost")).kd, Vec3::ONE);
    assert!(mesh.warnings.iter().any(|w| w.contains("ghost") && w.contains("m.obj")), "{:?}", mesh.warnings);
    assert_eq!(mesh.geometry.material_of, (0..7).collect::<Vec<u32>>());
}

#[test]
fn missing_mtl_warns_and_uses_the_default_material() {
    let dir = temp_dir("nomtl");
    let obj = "mtllib absent.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
    let mesh = load_obj(&write(&dir, "n.obj", obj)).unwrap();
    assert_eq!(mesh.warnings.len(), 1, "{:?}", mesh.warnings);
    assert!(mesh.warnings[0].contains("absent.mtl"));
    assert_eq!(mesh.materials.len(), 1);
    assert_eq!(mesh.materials[0].material, Material::default_diffuse());
    assert_eq!(mesh.geometry.material_of, [0]);
}

#[test]
fn unknown_usemtl_warns_with_its_line() {
    let dir = temp_dir("unknownmtl");
    write(&dir, "m.mtl", "newmtl a\nKd 1 1 1\n");
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\nusemtl nope\nf 1 2 3\n";
    let mesh = load_obj(&write(&dir, "u.obj", obj)).unwrap();
    assert!(mesh.warnings.iter().any(|w| w.contains("u.obj:7:") && w.contains("nope")), "{:?}", mesh.warnings);
    assert_eq!(mesh.materials.len(), 2);
    assert_eq!(mesh.geometry.material_of, [0, 1]);
}

#[test]
fn mesh_transform_is_scale_then_rotate_then_translate() {
    let dir = temp_dir("transform");
    write(&dir, "t.obj", "v 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
    let toml = r#"
        [camera]
        eye = [0, 0, 10]
        look_at = [0, 0, 0]
        [[light]]
        position = [0, 10, 0]
        intensity = 1
        [materials.grey]
        type = "diffuse"
        [[mesh]]
        path = "t.obj"
        material = "grey"
        transform = { scale = [2, 3, 4], rotate = [0, 0, 90], translate = [10, 20, 30] }
    "#;
    let scene = Scene::from_toml_str(toml, &dir.join("s.toml")).unwrap();
    let [a, b, c] = scene.geometry.triangle(0);
    // Scale: (2,0,0) (0,3,0) (0,0,4); rotate 90 degrees about z: (x, y) -> (-y, x); then translate.
    for (got, want) in [(a, [10.0, 22.0, 30.0]), (b, [7.0, 20.0, 30.0]), (c, [10.0, 20.0, 34.0])] {
        assert!(got.abs_diff_eq(Vec3::from_array(want), 1e-5), "{got} != {want:?}");
    }
    assert_eq!(scene.materials.len(), 1);
    assert_eq!(scene.geometry.material_of, [0]);
}

#[test]
fn mirroring_scale_keeps_faces_outward() {
    let toml = r#"
        [materials.m]
        type = "diffuse"
        [[box]]
        center = [0, 0, 0]
        size = 1
        material = "m"
        transform = { scale = [-1, 1, 1] }
    "#;
    let scene = Scene::from_toml_str(toml, Path::new("mirror.toml")).unwrap();
    for i in 0..scene.geometry.len() {
        let [a, b, c] = scene.geometry.triangle(i);
        assert!((b - a).cross(c - a).dot(a + b + c) > 0.0, "triangle {i} faces in");
    }
}

#[test]
fn geometry_follows_file_order_across_kinds() {
    let toml = r#"
        [materials.a]
        type = "diffuse"
        [materials.b]
        type = "mirror"
        [[quad]]
        origin = [0, 0, 0]
        u = [1, 0, 0]
        v = [0, 1, 0]
        material = "b"
        [[sphere]]
        center = [0, 0, 0]
        radius = 1
        subdivisions = 0
        material = "a"
        [[quad]]
        origin = [5, 0, 0]
        u = [1, 0, 0]
        v = [0, 1, 0]
        [[checkerboard]]
        center = [0, -1, 0]
        size = 2
        tiles = 2
        materials = ["b", "a"]
    "#;
    let scene = Scene::from_toml_str(toml, Path::new("order.toml")).unwrap();
    let g = &scene.geometry;
    assert_eq!(g.len(), 2 + 20 + 2 + 8);
    assert_eq!(g.triangle(0)[0], Vec3::ZERO);
    assert_eq!(g.triangle(22)[0], Vec3::new(5.0, 0.0, 0.0));
    let names: Vec<&str> = g.material_of.iter().map(|&m| scene.materials[m as usize].name.as_str()).collect();
    assert_eq!(&names[..3], ["b", "b", "a"]);
    assert_eq!(&names[22..24], ["default", "default"]);
    assert_eq!(&names[24..], ["b", "b", "a", "a", "a", "a", "b", "b"]);
    // No camera: framed automatically. No light: a warning.
    assert_eq!(scene.camera.fov_y, 45.0);
    assert!(scene.warnings.iter().any(|w| w.contains("light")));
}

#[test]
fn toml_settings_and_defaults() {
    let toml = r#"
        background = 0.25
        [camera]
        eye = [1, 2, 3]
        look_at = [0, 0, 0]
        up = [0, 0, 1]
        fov_y = 30
        aperture = 0.1
        [image]
        width = 320
        spp = 4
        [render]
        max_depth = 7
        cutoff = 0.01
        [[light]]
        position = [0, 5, 0]
        intensity = [1, 2, 3]
        [materials.p]
        type = "phong"
        ks = 0.5
        [materials.g]
        type = "dielectric"
        [[sphere]]
        center = [0, 0, 0]
        radius = 1
        material = "p"
    "#;
    let s = Scene::from_toml_str(toml, Path::new("settings.toml")).unwrap();
    assert_eq!(s.background, Vec3::splat(0.25));
    assert_eq!((s.camera.up, s.camera.fov_y, s.camera.aperture), (Vec3::Z, 30.0, 0.1));
    assert!((s.camera.focus_distance - 14f32.sqrt()).abs() < 1e-6);
    assert_eq!((s.image.width, s.image.height, s.image.spp), (320, 480, 4));
    assert_eq!((s.tree.max_depth, s.tree.cutoff), (7, 0.01));
    assert_eq!(s.lights[0].as_point().unwrap().intensity, Vec3::new(1.0, 2.0, 3.0));
    let p = phong(&s.materials[0].material);
    assert_eq!((p.kd, p.ks, p.ns, p.kr), (Vec3::splat(0.7), Vec3::splat(0.5), 32.0, Vec3::ZERO));
    assert_eq!(s.materials[1].material, Material::Dielectric(raystream::scene::Dielectric::smooth(1.5, Vec3::ONE)));
    assert_eq!(s.geometry.len(), 20 * 4usize.pow(5));
}

/// Projects `p` through the scene camera; true when it lands inside the image.
fn in_view(scene: &Scene, p: Vec3) -> bool {
    let c = &scene.camera;
    let forward = (c.look_at - c.eye).normalize();
    let right = forward.cross(c.up).normalize();
    let up = right.cross(forward);
    let d = p - c.eye;
    let depth = d.dot(forward);
    let half = (c.fov_y.to_radians() / 2.0).tan();
    depth > 0.0 && (d.dot(up) / depth).abs() <= half && (d.dot(right) / depth).abs() <= half * scene.image.aspect()
}

#[test]
fn bare_obj_is_framed_with_its_bounding_box_in_view() {
    let dir = temp_dir("bare");
    let obj = "v -3 0 -1\nv 7 0 -1\nv 7 2 5\nv -3 2 5\nf 1 2 3 4\n";
    let scene = load_scene(&write(&dir, "flat.OBJ", obj)).unwrap();
    let (lo, hi) = scene.geometry.bounds().unwrap();
    for k in 0..8 {
        let corner = Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        assert!(in_view(&scene, corner), "corner {corner} out of view");
    }
    assert_eq!((scene.image.width, scene.image.height, scene.image.spp), (640, 480, 1));
    assert_eq!(scene.camera.fov_y, 45.0);
    assert_eq!(scene.lights.len(), 1);
    let light = scene.lights[0].as_point().unwrap();
    let center = (lo + hi) / 2.0;
    assert!(light.position.y > scene.camera.eye.y, "light is not above the camera");
    assert!((light.position - center).length() > (scene.camera.eye - center).length(), "light is not behind");
    // Lit sensibly: the irradiance at the centre is near pi whatever the scene's size.
    let e = light.intensity.x / (light.position - center).length_squared();
    assert!((e - std::f32::consts::PI).abs() < 1e-3, "{e}");
    assert_eq!(scene.materials.len(), 1);
}

/// Independent fan triangulation of an OBJ's `v`/`f` lines, the way Embree's harness reads them.
fn reference_triangles(text: &str) -> Vec<[[f32; 3]; 3]> {
    let mut v: Vec<[f32; 3]> = Vec::new();
    let mut out = Vec::new();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => v.push([0, 1, 2].map(|_| w.next().unwrap().parse().unwrap())),
            Some("f") => {
                let idx: Vec<usize> = w
                    .map(|t| {
                        let i: isize = t.split('/').next().unwrap().parse().unwrap();
                        if i < 0 {
                            (v.len() as isize + i) as usize
                        } else {
                            i as usize - 1
                        }
                    })
                    .collect();
                for k in 1..idx.len().saturating_sub(1) {
                    out.push([v[idx[0]], v[idx[k]], v[idx[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    out
}

#[test]
fn conference_room_loads_in_face_order() {
    let path = repo().join("../shared/scenes/conference/conference.obj");
    if !path.exists() {
        println!("skipping: {} is absent", path.display());
        return;
    }
    let mesh = load_obj(&path).unwrap();
    assert_eq!(mesh.geometry.len(), 331_179);
    assert_eq!(mesh.materials.len(), 16);
    assert!(mesh.warnings.is_empty(), "{:?}", mesh.warnings);
    for m in &mesh.materials {
        let p = phong(&m.material);
        assert_eq!((p.ks, p.ns, p.kr), (Vec3::splat(0.25), 256.0, Vec3::splat(0.25)), "{}", m.name);
    }
    let (lo, hi) = mesh.geometry.bounds().unwrap();
    assert!(lo.abs_diff_eq(Vec3::new(-1020.13, -2.7924, -1055.66), 0.01), "{lo}");
    assert!(hi.abs_diff_eq(Vec3::new(1685.81, 650.293, 668.489), 0.01), "{hi}");
    let reference = reference_triangles(&std::fs::read_to_string(&path).unwrap());
    assert_eq!(reference.len(), mesh.geometry.len());
    for (i, want) in reference.iter().enumerate() {
        assert_eq!(mesh.geometry.triangle(i).map(|p| p.to_array()), *want, "triangle {i}");
    }
    // Materials follow usemtl in face order: the number of runs equals the file's material changes.
    let runs = 1 + mesh.geometry.material_of.windows(2).filter(|w| w[0] != w[1]).count();
    assert_eq!(runs, 818);
}

#[test]
fn conference_scene_file_finds_the_mesh_from_the_repository_root() {
    let path = repo().join("scenes/conference.toml");
    let mesh = repo().join("../shared/scenes/conference/conference.obj");
    if !mesh.exists() {
        // Without ../shared the scene names itself, the line of its mesh path, and where that path led.
        let msg = load_scene(&path).expect_err("loaded without its mesh").to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        let line = 1 + text.lines().position(|l| l.starts_with("path = ")).expect("a mesh path");
        let want = format!(
            "{}:{line}: mesh ../shared/scenes/conference/conference.obj (resolved {}) not found",
            path.display(),
            repo().canonicalize().unwrap().parent().unwrap().join("shared/scenes/conference/conference.obj").display()
        );
        assert_eq!(msg, want);
        return;
    }
    let scene = load_scene(&path).unwrap();
    assert_eq!(scene.geometry.len(), 331_179);
    assert_eq!(scene.camera.eye, Vec3::new(1500.0, 450.0, 500.0));
    assert_eq!(scene.camera.look_at, Vec3::new(0.0, 100.0, -400.0));
    assert_eq!(scene.camera.fov_y, 60.0);
    assert_eq!(scene.lights[0].as_point().unwrap().position, Vec3::new(300.0, 600.0, -200.0));
}

#[test]
fn bunny_loads_if_present() {
    let path = repo().join("../shared/scenes/bunny/bunny.obj");
    if !path.exists() {
        println!("skipping: {} is absent", path.display());
        return;
    }
    let scene = load_scene(&path).unwrap();
    assert_eq!(scene.geometry.len(), 69_451);
    assert_eq!(scene.materials.len(), 1);
}

/// The nearest triangle hit by the ray `o + t d`, `t > 1e-4`, by brute force.
fn nearest_hit(scene: &Scene, o: Vec3, d: Vec3) -> Option<(usize, f32)> {
    let mut best: Option<(usize, f32)> = None;
    for i in 0..scene.geometry.len() {
        let [a, b, c] = scene.geometry.triangle(i);
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = (o - a) / det;
        let (u, q) = (s.dot(p), s.cross(e1));
        let v = d.dot(q);
        let t = e2.dot(q);
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 1e-4 && best.is_none_or(|(_, bt)| t < bt) {
            best = Some((i, t));
        }
    }
    best
}

#[test]
fn glass_and_metal_camera_rays_go_past_depth_ten() {
    let scene = load_scene(&repo().join("scenes/glass_and_metal.toml")).unwrap();
    let c = &scene.camera;
    // The camera ray straight at the left mirror (perpendicular to both mirrors) is in view...
    let d = Vec3::NEG_X;
    let forward = (c.look_at - c.eye).normalize();
    let half_x = ((c.fov_y.to_radians() / 2.0).tan() * scene.image.aspect()).atan();
    assert!(d.angle_between(forward) < half_x);
    // ...and bounces between the mirrors until max_depth, missing everything else.
    let (mut o, mut d) = (c.eye, d);
    let mut depth = 0;
    while depth <= 12 {
        let Some((i, t)) = nearest_hit(&scene, o, d) else { break };
        if !matches!(scene.materials[scene.geometry.material_of[i] as usize].material, Material::Mirror(_)) {
            break;
        }
        let [a, b, c] = scene.geometry.triangle(i);
        let n = (b - a).cross(c - a).normalize();
        o += t * d;
        d -= 2.0 * d.dot(n) * n;
        depth += 1;
    }
    assert!(depth > 10, "only {depth} mirror bounces");
}

#[test]
fn indented_lines_and_tab_separated_names_are_read_as_the_scan_reads_them() {
    let dir = temp_dir("whitespace");
    write(&dir, "m.mtl", "newmtl red\nKd 1 0 0\n");
    let obj = "mtllib\tm.mtl\n  v 0 0 0\n\tv 1 0 0\nv 0 1 0\n  usemtl   red\n f 1 2 3\n";
    let mesh = load_obj(&write(&dir, "w.obj", obj)).unwrap();
    assert!(mesh.warnings.is_empty(), "{:?}", mesh.warnings);
    assert_eq!(mesh.geometry.len(), 1);
    assert_eq!(mesh.materials[mesh.geometry.material_of[0] as usize].name, "red");
}

#[test]
fn obj_normals_are_shading_normals_only_on_faces_that_name_them_at_every_corner() {
    let dir = temp_dir("vn");
    let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
               vn 0 0 2\nvn 1 0 1\nvn 0 0 0\n\
               f 1//1 2//2 3//1 4//2\n\
               f 1 2 3\n\
               f 1/ 2//1 3//2\n\
               g other\n\
               f 3//2 4//1 1//1\n\
               f 1//3 2//1 3//1\n";
    let mesh = load_obj(&write(&dir, "n.obj", obj)).unwrap();
    let g = &mesh.geometry;
    assert_eq!(g.len(), 6);
    let (up, lean) = (Vec3::Z, Vec3::new(1.0, 0.0, 1.0).normalize());
    let normals = |i: usize| g.shading_normals(i).map(|n| n.map(|v| (v * 1e5).round()));
    let want = |n: [Vec3; 3]| Some(n.map(|v| (v * 1e5).round()));
    // The quad fans into (1 2 3) and (1 3 4); normals come unit length.
    assert_eq!(normals(0), want([up, lean, up]));
    assert_eq!(normals(1), want([up, up, lean]));
    // No normals, or only some corners' normals: flat.
    assert_eq!(g.shading_normals(2), None);
    assert_eq!(g.shading_normals(3), None);
    // A later group's face refers to the same normals.
    assert_eq!(normals(4), want([lean, up, up]));
    // A zero normal cannot shade: the face is flat.
    assert_eq!(g.shading_normals(5), None);
    assert!(g.has_shading_normals());
    // Without any `vn`, nothing is stored.
    let mesh = load_obj(&write(&dir, "plain.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")).unwrap();
    assert!(mesh.geometry.normals.is_empty() && mesh.geometry.normal_indices.is_empty());
}

#[test]
fn shading_normals_follow_the_transform_and_smooth_false_drops_them() {
    let dir = temp_dir("vn-transform");
    write(&dir, "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1 1 0\nvn 0 0 1\nf 1//1 2//1 3//2\n");
    let scene = |extra: &str| {
        let toml = format!(
            "[materials.m]\ntype = \"diffuse\"\n[[mesh]]\npath = \"t.obj\"\nmaterial = \"m\"\n{extra}\n\
             [[sphere]]\ncenter = [0, 0, 0]\nradius = 1\nsubdivisions = 1\nmaterial = \"m\"\n{extra}\n"
        );
        Scene::from_toml_str(&toml, &dir.join("s.toml")).unwrap()
    };
    // Scale (2, 1, 1) then a quarter turn about z: normals go through the inverse transpose, (x, y) -> (-y, x / 2).
    let s = scene("transform = { scale = [2, 1, 1], rotate = [0, 0, 90] }");
    let [a, _, c] = s.geometry.shading_normals(0).unwrap();
    assert!(a.abs_diff_eq(Vec3::new(-1.0, 0.5, 0.0).normalize(), 1e-6), "{a}");
    assert!(c.abs_diff_eq(Vec3::Z, 1e-6), "{c}");
    // The sphere's normals stay radial under a uniform scale and a mirroring one.
    let s = scene("transform = { scale = [-3, 3, 3], translate = [5, 0, 0] }");
    for i in 1..s.geometry.len() {
        let normals = s.geometry.shading_normals(i).unwrap();
        for (p, n) in s.geometry.triangle(i).into_iter().zip(normals) {
            assert!(((p - Vec3::new(5.0, 0.0, 0.0)) / 3.0).abs_diff_eq(n, 1e-5), "{p}: {n}");
        }
    }
    // `smooth = false`: every triangle of both entries is flat.
    let s = scene("smooth = false");
    assert!(!s.geometry.has_shading_normals());
    assert!((0..s.geometry.len()).all(|i| s.geometry.shading_normals(i).is_none()));
    // `smooth = true` is the default.
    assert_eq!(scene("smooth = true").geometry, scene("").geometry);
}

#[test]
fn flat_shapes_after_smooth_ones_stay_flat() {
    let toml = r#"
        [materials.m]
        type = "diffuse"
        [[box]]
        center = [0, 0, 0]
        size = 1
        material = "m"
        [[sphere]]
        center = [3, 0, 0]
        radius = 1
        subdivisions = 0
        material = "m"
        [[quad]]
        origin = [0, 0, 5]
        u = [1, 0, 0]
        v = [0, 1, 0]
        material = "m"
    "#;
    let g = Scene::from_toml_str(toml, Path::new("order.toml")).unwrap().geometry;
    assert_eq!(g.len(), 12 + 20 + 2);
    let smooth: Vec<bool> = (0..g.len()).map(|i| g.shading_normals(i).is_some()).collect();
    assert_eq!(smooth, [vec![false; 12], vec![true; 20], vec![false; 2]].concat());
}
