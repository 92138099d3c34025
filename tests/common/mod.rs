//! Scenes built in code for the pipeline tests, so they depend on no file.
#![allow(dead_code)] // each test binary uses its own subset of these helpers

use glam::Vec3;
use raystream::scene::*;

/// A scene with nothing in it yet: camera at `eye` looking at `look_at`, `width` x `height` at 1 spp.
pub fn empty_scene(eye: Vec3, look_at: Vec3, width: u32, height: u32) -> Scene {
    Scene {
        geometry: Geometry::default(),
        materials: Vec::new(),
        lights: Vec::new(),
        camera: Camera { eye, look_at, up: Vec3::Y, fov_y: 40.0, aperture: 0.0, focus_distance: 1.0 },
        image: ImageSettings { width, height, spp: 1, sampler: Default::default() },
        tree: TreeSettings::default(),
        background: Vec3::ZERO,
        warnings: Vec::new(),
        frame: None,
        camera_motion: None,
        shutter_geometry: None,
    }
}

/// Adds `material` and returns its index.
pub fn add_material(scene: &mut Scene, name: &str, material: Material) -> u32 {
    scene.materials.push(NamedMaterial { name: name.into(), material });
    scene.materials.len() as u32 - 1
}

/// Adds a triangle.
pub fn add_triangle(scene: &mut Scene, corners: [Vec3; 3], material: u32) {
    let g = &mut scene.geometry;
    let base = g.positions.len() as u32;
    g.positions.extend(corners);
    g.indices.push([base, base + 1, base + 2]);
    g.material_of.push(material);
}

/// Adds the quad `a b c d` (in order around its edge) as two triangles.
pub fn add_quad(scene: &mut Scene, [a, b, c, d]: [Vec3; 4], material: u32) {
    add_triangle(scene, [a, b, c], material);
    add_triangle(scene, [a, c, d], material);
}

/// Adds an axis-aligned box.
pub fn add_box(scene: &mut Scene, lo: Vec3, hi: Vec3, material: u32) {
    let c = |x: bool, y: bool, z: bool| {
        Vec3::new(if x { hi.x } else { lo.x }, if y { hi.y } else { lo.y }, if z { hi.z } else { lo.z })
    };
    let faces = [
        [c(false, false, false), c(false, true, false), c(true, true, false), c(true, false, false)],
        [c(false, false, true), c(true, false, true), c(true, true, true), c(false, true, true)],
        [c(false, false, false), c(false, false, true), c(false, true, true), c(false, true, false)],
        [c(true, false, false), c(true, true, false), c(true, true, true), c(true, false, true)],
        [c(false, false, false), c(true, false, false), c(true, false, true), c(false, false, true)],
        [c(false, true, false), c(false, true, true), c(true, true, true), c(true, true, false)],
    ];
    for f in faces {
        add_quad(scene, f, material);
    }
}

/// Adds a UV sphere with shared vertices.
pub fn add_sphere(scene: &mut Scene, center: Vec3, radius: f32, material: u32, rings: u32) {
    let g = &mut scene.geometry;
    let base = g.positions.len() as u32;
    let segments = rings * 2;
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let dir = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
            g.positions.push(center + radius * dir);
        }
    }
    let v = |r: u32, s: u32| base + r * segments + s % segments;
    for r in 0..rings {
        for s in 0..segments {
            let (a, b, c, d) = (v(r, s), v(r, s + 1), v(r + 1, s + 1), v(r + 1, s));
            if r != 0 {
                g.indices.push([a, b, c]);
                g.material_of.push(material);
            }
            if r != rings - 1 {
                g.indices.push([a, c, d]);
                g.material_of.push(material);
            }
        }
    }
}

pub fn diffuse(kd: f32) -> Material {
    Material::Phong(Phong { kd: Vec3::splat(kd), ks: Vec3::ZERO, ns: 1.0, kr: Vec3::ZERO, emission: Vec3::ZERO })
}

pub fn glossy(kd: Vec3, ks: f32, ns: f32, kr: f32) -> Material {
    Material::Phong(Phong { kd, ks: Vec3::splat(ks), ns, kr: Vec3::splat(kr), emission: Vec3::ZERO })
}

pub fn mirror(kr: f32) -> Material {
    Material::Mirror(Mirror { kr: Vec3::splat(kr) })
}

pub fn glass(ior: f32) -> Material {
    Material::Dielectric(Dielectric::smooth(ior, Vec3::ONE))
}

/// A small scene with every material kind: a glossy floor, a mirror box, a glass sphere with a glass sphere
/// inside it, two lights. Camera rays reach beyond depth 10.
pub fn mixed_scene(width: u32, height: u32) -> Scene {
    let mut s = empty_scene(Vec3::new(0.0, 2.0, 6.0), Vec3::new(0.0, 0.8, 0.0), width, height);
    let floor = add_material(&mut s, "floor", glossy(Vec3::new(0.6, 0.5, 0.4), 0.3, 40.0, 0.2));
    let wall = add_material(&mut s, "wall", diffuse(0.7));
    let mirror_m = add_material(&mut s, "mirror", mirror(0.9));
    let outer = add_material(&mut s, "outer glass", glass(1.5));
    let inner = add_material(&mut s, "inner glass", glass(1.9));
    add_quad(
        &mut s,
        [Vec3::new(-5.0, 0.0, -5.0), Vec3::new(-5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, -5.0)],
        floor,
    );
    add_quad(
        &mut s,
        [Vec3::new(-5.0, 0.0, -3.0), Vec3::new(5.0, 0.0, -3.0), Vec3::new(5.0, 4.0, -3.0), Vec3::new(-5.0, 4.0, -3.0)],
        wall,
    );
    add_box(&mut s, Vec3::new(1.2, 0.0, -1.5), Vec3::new(2.2, 2.0, -0.5), mirror_m);
    add_sphere(&mut s, Vec3::new(-0.5, 1.0, 0.5), 1.0, outer, 12);
    add_sphere(&mut s, Vec3::new(-0.5, 1.0, 0.5), 0.5, inner, 8);
    s.lights.push(PointLight { position: Vec3::new(2.0, 5.0, 3.0), intensity: Vec3::splat(30.0) }.into());
    s.lights.push(PointLight { position: Vec3::new(-3.0, 3.0, 1.0), intensity: Vec3::new(8.0, 6.0, 4.0) }.into());
    s.background = Vec3::new(0.1, 0.15, 0.2);
    s
}

/// A fresh, empty directory under the system temp dir, unique to `group`, `test` and this process.
pub fn temp_dir(group: &str, test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("raystream-{group}-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The path of the external program `name`: `$RAYSTREAM_<NAME>` when set (upper case, `-` as `_`), else `name`
/// found on `PATH`. A missing tool fails the test with `install` (how to get it): the tests that call this are
/// built only with the `tools` feature, which says the tools are meant to be there.
pub fn required_tool(name: &str, install: &str) -> std::path::PathBuf {
    let var = format!("RAYSTREAM_{}", name.to_ascii_uppercase().replace('-', "_"));
    if let Some(path) = std::env::var_os(&var) {
        let path = std::path::PathBuf::from(path);
        assert!(path.is_file(), "{var}={} is not a file", path.display());
        return path;
    }
    let found = std::env::var_os("PATH")
        .and_then(|paths| std::env::split_paths(&paths).map(|dir| dir.join(name)).find(|p| p.is_file()));
    found.unwrap_or_else(|| {
        panic!(
            "this test needs `{name}`, which is neither on PATH nor given as {var}=/path/to/{name}. Install it: \
             {install}; or build the tests without the `tools` feature."
        )
    })
}
