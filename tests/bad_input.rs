//! Bad input: every case is an error (never a panic) whose one-line message names the file and, where the problem
//! sits on a line, `FILE:LINE:`.

mod common;

use std::path::{Path, PathBuf};

use common::write;

use raystream::output::{write_image, ImageFormat};
use raystream::scene::{load_scene, obj::load_obj, Scene};
use raystream::Error;

/// A fresh directory for `test`.
fn temp_dir(test: &str) -> PathBuf {
    common::temp_dir("bad-input", test)
}

/// Asserts the error is one line, names `file` and, when given, `file:line:`; returns the message.
fn check(err: Error, file: &Path, line: Option<usize>) -> String {
    let msg = err.to_string();
    assert!(!msg.contains('\n'), "not one line: {msg}");
    let name = file.display().to_string();
    match line {
        Some(line) => assert!(msg.starts_with(&format!("{name}:{line}: ")), "expected {name}:{line}: in `{msg}`"),
        None => assert!(msg.starts_with(&name), "expected {name} in `{msg}`"),
    }
    msg
}

fn obj_error(test: &str, text: &str) -> (Error, PathBuf) {
    let dir = temp_dir(test);
    let path = write(&dir, "bad.obj", text);
    (load_obj(&path).expect_err("loaded a bad OBJ"), path)
}

fn toml_error(text: &str) -> Error {
    Scene::from_toml_str(text, Path::new("scenes/bad.toml")).expect_err("parsed a bad scene")
}

const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

/// A valid scene with one sphere, to which a test adds one bad thing.
const SCENE: &str = "[materials.m]\ntype = \"diffuse\"\n[[sphere]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n";

#[test]
fn missing_obj_file() {
    let path = temp_dir("missing").join("nowhere.obj");
    let err = load_scene(&path).unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    check(err, &path, None);
}

#[test]
fn missing_scene_file() {
    let path = temp_dir("missing-toml").join("nowhere.toml");
    let err = load_scene(&path).unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    check(err, &path, None);
}

#[test]
fn missing_mesh_named_by_a_scene() {
    // The scene's error: its file and the line of `path`, the path as written and where it led.
    let dir = temp_dir("missing-mesh");
    let scene = write(&dir, "s.toml", "[[mesh]]\npath = \"gone.obj\"\n");
    let msg = check(load_scene(&scene).unwrap_err(), &scene, Some(2));
    let resolved = dir.canonicalize().unwrap().join("gone.obj");
    assert_eq!(msg, format!("{}:2: mesh gone.obj (resolved {}) not found", scene.display(), resolved.display()));
}

#[test]
fn unknown_scene_extension() {
    let path = temp_dir("ext").join("scene.blend");
    check(load_scene(&path).unwrap_err(), &path, None);
}

#[test]
fn malformed_obj_vertex() {
    let (err, path) = obj_error("vertex", "# a comment\nv 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n");
    let msg = check(err, &path, Some(3));
    assert!(msg.contains("vertex"), "{msg}");
}

#[test]
fn malformed_obj_face() {
    let (err, path) = obj_error("face", &format!("{TRIANGLE}f 1 2 x\n"));
    check(err, &path, Some(4));
}

#[test]
fn out_of_range_face_index() {
    let (err, path) = obj_error("range", &format!("{TRIANGLE}f 1 2 3\nf 1 2 4\n"));
    let msg = check(err, &path, Some(5));
    assert!(msg.contains("out of range"), "{msg}");
}

#[test]
fn out_of_range_negative_face_index() {
    let (err, path) = obj_error("negative", &format!("{TRIANGLE}f -1 -2 -4\n"));
    check(err, &path, Some(4));
}

#[test]
fn zero_face_index() {
    let (err, path) = obj_error("zero", &format!("{TRIANGLE}f 0 1 2\n"));
    check(err, &path, Some(4));
}

#[test]
fn huge_texture_index_does_not_panic() {
    let (err, path) = obj_error("huge", &format!("{TRIANGLE}vt 0 0\nf 1/-99999999 2/1 3/1\n"));
    check(err, &path, Some(5));
}

#[test]
fn nan_coordinate() {
    let (err, path) = obj_error("nan", "v 0 0 0\nv 1 0 0\nv 0 NaN 0\nf 1 2 3\n");
    let msg = check(err, &path, Some(3));
    assert!(msg.contains("finite"), "{msg}");
}

#[test]
fn inf_coordinate() {
    let (err, path) = obj_error("inf", "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n");
    check(err, &path, Some(2));
}

#[test]
fn overflowing_coordinate() {
    let (err, path) = obj_error("overflow", "v 0 0 0\nv 1e40 0 0\nv 0 1 0\nf 1 2 3\n");
    check(err, &path, Some(2));
}

#[test]
fn empty_mesh() {
    let (err, path) = obj_error("empty", TRIANGLE);
    let msg = check(err, &path, None);
    assert!(msg.contains("no triangles"), "{msg}");
}

#[test]
fn empty_file() {
    let (err, path) = obj_error("emptyfile", "");
    check(err, &path, None);
}

#[test]
fn not_utf8() {
    let dir = temp_dir("utf8");
    let path = dir.join("bin.obj");
    std::fs::write(&path, b"v 0 0 0\nv 1 0 0\nv 0 1 \xff\xfe\nf 1 2 3\n").unwrap();
    check(load_obj(&path).unwrap_err(), &path, Some(3));
}

#[test]
fn malformed_mtl() {
    let dir = temp_dir("mtl");
    let mtl = write(&dir, "m.mtl", "newmtl a\nKd 0.5 0.5 0.5\n\nnewmtl b\nKd 0.5\n");
    let obj = write(&dir, "m.obj", &format!("mtllib m.mtl\n{TRIANGLE}usemtl a\nf 1 2 3\n"));
    let msg = check(load_obj(&obj).unwrap_err(), &mtl, Some(5));
    assert!(msg.contains("Kd"), "{msg}");
}

#[test]
fn malformed_mtl_number() {
    let dir = temp_dir("mtl-number");
    let mtl = write(&dir, "m.mtl", "newmtl a\nNs shiny\n");
    let obj = write(&dir, "m.obj", &format!("mtllib m.mtl\n{TRIANGLE}f 1 2 3\n"));
    check(load_obj(&obj).unwrap_err(), &mtl, Some(2));
}

#[test]
fn malformed_toml() {
    let msg = check(toml_error("[camera]\neye = [0, 0\n"), Path::new("scenes/bad.toml"), Some(2));
    assert!(!msg.contains('|'), "{msg}");
}

#[test]
fn unknown_key_with_line() {
    let text = format!("{SCENE}[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = 40\n");
    let msg = check(toml_error(&text), Path::new("scenes/bad.toml"), Some(10));
    assert!(msg.contains("fov"), "{msg}");
}

#[test]
fn unknown_table_with_line() {
    let msg = check(toml_error(&format!("{SCENE}\n[camra]\n")), Path::new("scenes/bad.toml"), Some(8));
    assert!(msg.contains("camra"), "{msg}");
}

#[test]
fn unknown_key_in_a_shape() {
    let text = format!("{SCENE}[[sphere]]\ncenter = [0, 0, 0]\nradius = 1\ncolour = \"red\"\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(10));
}

#[test]
fn key_of_another_material_type() {
    let text = format!("{SCENE}[materials.x]\ntype = \"mirror\"\nior = 1.5\n");
    let msg = check(toml_error(&text), Path::new("scenes/bad.toml"), Some(9));
    assert!(msg.contains("ior"), "{msg}");
}

#[test]
fn unknown_material_type() {
    let text = format!("{SCENE}[materials.x]\ntype = \"metal\"\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(8));
}

#[test]
fn zero_image_size() {
    let msg = check(toml_error(&format!("{SCENE}[image]\nwidth = 0\n")), Path::new("scenes/bad.toml"), Some(8));
    assert!(msg.contains("width"), "{msg}");
}

#[test]
fn absurd_image_size() {
    let text = format!("{SCENE}[image]\nwidth = 100000\nheight = 100\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(8));
}

#[test]
fn too_many_samples() {
    let text = format!("{SCENE}[image]\nwidth = 16384\nheight = 16384\nspp = 2\n");
    let msg = check(toml_error(&text), Path::new("scenes/bad.toml"), Some(7));
    assert!(msg.contains("samples"), "{msg}");
}

#[test]
fn negative_image_size() {
    check(toml_error(&format!("{SCENE}[image]\nheight = -480\n")), Path::new("scenes/bad.toml"), Some(8));
}

#[test]
fn unknown_material_name() {
    let text = format!("{SCENE}[[sphere]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"chrome\"\n");
    let msg = check(toml_error(&text), Path::new("scenes/bad.toml"), Some(10));
    assert!(msg.contains("chrome"), "{msg}");
}

#[test]
fn unknown_checkerboard_material() {
    let text = format!("{SCENE}[[checkerboard]]\ncenter = [0, 0, 0]\nsize = 1\nmaterials = [\"m\",\n \"nope\"]\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(11));
}

#[test]
fn unknown_mesh_material_override() {
    let dir = temp_dir("override");
    write(&dir, "t.obj", &format!("{TRIANGLE}f 1 2 3\n"));
    let scene = write(&dir, "s.toml", "[[mesh]]\npath = \"t.obj\"\nmaterial = \"nope\"\n");
    check(load_scene(&scene).unwrap_err(), &scene, Some(3));
}

#[test]
fn non_finite_numbers_in_toml() {
    for (value, line) in [("nan", 8), ("inf", 8), ("-inf", 8), ("1e39", 8)] {
        let text = format!("{SCENE}[[light]]\nposition = [0, {value}, 0]\nintensity = 1\n");
        check(toml_error(&text), Path::new("scenes/bad.toml"), Some(line));
    }
    let text = format!("{SCENE}[[light]]\nposition = [0, 1, 0]\nintensity = nan\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(9));
}

#[test]
fn bad_fov() {
    for fov in ["0", "180", "-5", "400"] {
        let text = format!("{SCENE}[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = {fov}\n");
        check(toml_error(&text), Path::new("scenes/bad.toml"), Some(10));
    }
}

#[test]
fn degenerate_camera() {
    let text = format!("{SCENE}[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 5]\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), None);
    let text = format!("{SCENE}[camera]\neye = [0, 0, 5]\nlook_at = [0, 5, 5]\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), None);
}

#[test]
fn max_depth_over_the_limit() {
    let text = format!("{SCENE}[render]\nmax_depth = 100000\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(8));
}

#[test]
fn bad_cutoff() {
    check(toml_error(&format!("{SCENE}[render]\ncutoff = 2\n")), Path::new("scenes/bad.toml"), Some(8));
}

#[test]
fn bad_shape_parameters() {
    let cases = [
        "[[sphere]]\ncenter = [0, 0, 0]\nradius = -1\n",
        "[[sphere]]\ncenter = [0, 0, 0]\nradius = 1\nsubdivisions = 12\n",
        "[[checkerboard]]\ncenter = [0, 0, 0]\nsize = 1\ntiles = 0\nmaterials = [\"m\", \"m\"]\n",
        "[[box]]\ncenter = [0, 0, 0]\nsize = [1, 0, 1]\n",
        "[[box]]\ncenter = [0, 0, 0]\nsize = 1\ntransform = { scale = 0 }\n",
        "[[quad]]\norigin = [0, 0, 0]\nu = [1, 0, 0]\nv = [2, 0, 0]\n",
        "[[checkerboard]]\ncenter = [0, 0, 0]\nsize = 1\nmaterials = [\"m\"]\n",
        "[[light]]\nposition = [0, 0, 0]\nintensity = -1\n",
        "[[light]]\nposition = [0, 0, 0]\nintensity = [1, 1]\n",
        "[materials.n]\ntype = \"dielectric\"\nior = 0\n",
    ];
    for case in cases {
        let err = toml_error(&format!("{SCENE}{case}"));
        let msg = err.to_string();
        let line: usize = msg.split(':').nth(1).and_then(|l| l.parse().ok()).unwrap_or(0);
        assert!(line > 6, "{case}: no line in `{msg}`");
        check(err, Path::new("scenes/bad.toml"), Some(line));
    }
}

#[test]
fn scene_without_geometry() {
    let err = Scene::from_toml_str("[[light]]\nposition = [0, 1, 0]\nintensity = 1\n", Path::new("e.toml"));
    check(err.unwrap_err(), Path::new("e.toml"), None);
}

#[test]
fn error_in_a_mesh_names_the_obj_and_its_line() {
    let dir = temp_dir("nested");
    let obj = write(&dir, "bad.obj", &format!("{TRIANGLE}f 1 2 9\n"));
    let scene = write(&dir, "s.toml", "[[mesh]]\npath = \"bad.obj\"\n");
    check(load_scene(&scene).unwrap_err(), &obj, Some(4));
}

#[test]
fn bad_output_extension() {
    let path = temp_dir("out").join("image.jpg");
    check(ImageFormat::from_path(&path).unwrap_err(), &path, None);
    check(write_image(&path, 1, 1, &[0.0; 3]).unwrap_err(), &path, None);
    assert!(!path.exists());
}

#[test]
fn output_into_a_missing_directory() {
    let path = temp_dir("outdir").join("no").join("image.exr");
    check(write_image(&path, 1, 1, &[0.0; 3]).unwrap_err(), &path, None);
}

/// Every prefix of valid files, and a few mangled bytes, must give a result or an error, never a panic.
#[test]
fn truncated_and_mangled_inputs_never_panic() {
    let dir = temp_dir("fuzz");
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1\nvt 0 0\nvn 0 0 1\nusemtl a\nf 1/1/1 2/1/1 3/1/1 4\n";
    let mtl = "newmtl a\nKd 0.5 0.5 0.5\nKs 1 1 1\nNs 20\nd 0.5\nillum 7\nNi 1.4\n";
    write(&dir, "m.mtl", mtl);
    for cut in 0..=obj.len() {
        let path = write(&dir, "t.obj", &obj[..cut]);
        let _ = load_obj(&path);
    }
    for cut in 0..=mtl.len() {
        write(&dir, "m.mtl", &mtl[..cut]);
        let _ = load_obj(&write(&dir, "t.obj", obj));
    }
    let scene = raystream::scene::DEFAULT_SCENE_TOML;
    for cut in (0..=scene.len()).step_by(7) {
        let Some(prefix) = scene.get(..cut) else { continue };
        let _ = Scene::from_toml_str(prefix, Path::new("cut.toml"));
    }
    for (i, b) in obj.bytes().enumerate() {
        for junk in [b'/', b'-', b' ', b'9', b'\n'] {
            if b != junk {
                let mut bytes = obj.as_bytes().to_vec();
                bytes[i] = junk;
                std::fs::write(dir.join("t.obj"), &bytes).unwrap();
                let _ = load_obj(&dir.join("t.obj"));
            }
        }
    }
}

#[test]
fn geometry_that_overflows_to_infinity() {
    let text = format!("{SCENE}[[box]]\ncenter = [0, 0, 0]\nsize = 3e38\ntransform = {{ scale = 10 }}\n");
    check(toml_error(&text), Path::new("scenes/bad.toml"), Some(7));
}

#[test]
fn bare_obj_too_large_to_frame() {
    let dir = temp_dir("huge-frame");
    let path = write(&dir, "huge.obj", "v -3e38 0 0\nv 3e38 0 0\nv 0 3e38 0\nf 1 2 3\n");
    check(load_scene(&path).expect_err("framed an overflowing box"), &path, None);
}

#[test]
fn missing_mesh_through_root_and_dot_dot_names_the_resolved_path() {
    // As in scenes/conference.toml: `root` and `..` lead out of the scene's folder to a mesh that is not there.
    let dir = temp_dir("missing-mesh-root");
    let text = "# comment\nroot = \"..\"\n\n[[mesh]]\nmaterial = \"m\"\npath = \"../shared/x/none.obj\"\n\n\
                [materials.m]\ntype = \"diffuse\"\n";
    std::fs::create_dir_all(dir.join("scenes")).unwrap();
    let scene = write(&dir.join("scenes"), "s.toml", text);
    let msg = check(load_scene(&scene).unwrap_err(), &scene, Some(6));
    let resolved = dir.canonicalize().unwrap().parent().unwrap().join("shared/x/none.obj");
    let want = format!("mesh ../shared/x/none.obj (resolved {}) not found", resolved.display());
    assert!(msg.ends_with(&want), "`{msg}` does not end with `{want}`");
}

#[test]
fn unreadable_mesh_named_by_a_scene() {
    // A mesh path that is a directory: not "not found", but the scene's error all the same.
    let dir = temp_dir("mesh-dir");
    std::fs::create_dir_all(dir.join("d.obj")).unwrap();
    let scene = write(&dir, "s.toml", "[materials.m]\ntype = \"diffuse\"\n[[mesh]]\npath = \"d.obj\"\n");
    let msg = check(load_scene(&scene).unwrap_err(), &scene, Some(4));
    assert!(msg.contains("mesh d.obj (resolved ") && msg.contains(") cannot be read: "), "{msg}");
}

/// Rays the kernels cannot answer meaningfully (NaN or infinite values, a zero direction, an interval that starts
/// behind the origin or ends before it starts) are misses and not occluded, with either kernel, and do not change
/// the answers of the valid rays they share a packet with.
#[test]
fn invalid_rays_are_misses_and_leave_their_packet_alone() {
    use glam::Vec3;
    use raystream::bvh::Bvh;
    use raystream::ray::{Hit, Ray};
    use raystream::trace::{is_valid, trace_closest, trace_occluded, Kernel};

    // A 4x4 grid of unit quads in z = 0, seen from above.
    let mut tris = Vec::new();
    for y in 0..4 {
        for x in 0..4 {
            let (x, y) = (x as f32, y as f32);
            let [a, b, c, d] = [
                Vec3::new(x, y, 0.0),
                Vec3::new(x + 1.0, y, 0.0),
                Vec3::new(x + 1.0, y + 1.0, 0.0),
                Vec3::new(x, y + 1.0, 0.0),
            ];
            tris.extend([[a, b, c], [a, c, d]]);
        }
    }
    let bvh = Bvh::build(&tris);
    let down =
        |x: f32, y: f32| Ray { origin: Vec3::new(x, y, 2.0), direction: Vec3::NEG_Z, tnear: 0.0, tfar: f32::INFINITY };
    let (inf, nan) = (f32::INFINITY, f32::NAN);
    let invalid = [
        Ray { origin: Vec3::new(nan, 1.0, 2.0), ..down(1.0, 1.0) },
        Ray { origin: Vec3::new(1.0, inf, 2.0), ..down(1.0, 1.0) },
        Ray { direction: Vec3::new(0.0, nan, -1.0), ..down(1.0, 1.0) },
        Ray { direction: Vec3::new(0.0, 0.0, -inf), ..down(1.0, 1.0) },
        Ray { direction: Vec3::ZERO, ..down(1.0, 1.0) },
        Ray { tnear: 3.0, tfar: 2.5, ..down(1.0, 1.0) },
        Ray { tnear: -1.0, ..down(1.0, 1.0) },
        Ray { tnear: nan, ..down(1.0, 1.0) },
        Ray { tfar: nan, ..down(1.0, 1.0) },
        // Origin below the grid looking down, interval reaching back over it: only a negative tnear could hit.
        Ray { origin: Vec3::new(1.5, 1.5, -1.0), tnear: -5.0, ..down(1.0, 1.0) },
    ];
    // Valid and invalid rays interleaved, so every packet of 4 or 16 holds both.
    let mut rays = Vec::new();
    for (i, bad) in invalid.iter().enumerate() {
        rays.push(down(0.3 + 0.35 * i as f32, 0.6 + 0.3 * i as f32));
        rays.push(*bad);
    }
    assert_eq!(rays.iter().filter(|r| !is_valid(r)).count(), invalid.len());
    let valid: Vec<Ray> = rays.iter().copied().filter(is_valid).collect();
    let reference: Vec<Hit> = valid.iter().map(|r| bvh.intersect(r)).collect();
    assert!(reference.iter().all(Hit::is_hit), "every valid ray is aimed at the grid");
    for (kernel, packet) in [(Kernel::Single, 1), (Kernel::Packet, 4), (Kernel::Packet, 16), (Kernel::Wide, 1)] {
        let hits = trace_closest(&bvh, &rays, kernel, packet, 1).unwrap();
        let occluded = trace_occluded(&bvh, &rays, kernel, packet, 1).unwrap();
        for (i, r) in rays.iter().enumerate() {
            if !is_valid(r) {
                assert_eq!(hits[i], Hit::NONE, "{kernel:?} {packet}: ray {i} {r:?}");
                assert!(!occluded[i], "{kernel:?} {packet}: ray {i} {r:?}");
            }
        }
        let got: Vec<Hit> = rays.iter().zip(&hits).filter(|(r, _)| is_valid(r)).map(|(_, h)| *h).collect();
        assert_eq!(got, reference, "{kernel:?} {packet}");
        assert!(rays.iter().zip(&occluded).filter(|(r, _)| is_valid(r)).all(|(_, &o)| o), "{kernel:?} {packet}");
    }
}

/// A packet shape built field by field, bypassing `PacketShape::new`, is refused by the render rather than making
/// no packets (a zero side) or overflowing a packet's lanes (more than 256 rays).
#[test]
fn hand_built_packet_shapes_out_of_range_are_errors() {
    use raystream::generate::PacketShape;
    use raystream::policy::Policy;
    use raystream::render::{RenderOptions, Renderer};
    let mut scene = raystream::scene::default_scene();
    scene.image.width = 16;
    scene.image.height = 16;
    let renderer = Renderer::new(&scene).unwrap();
    for (width, height) in [(0, 8), (8, 0), (300, 1), (17, 16)] {
        let options = RenderOptions { packet: PacketShape { width, height }, ..RenderOptions::default() };
        let err = renderer.render(&Policy::RayType, &options).unwrap_err().to_string();
        assert!(err.contains(&format!("packet {width}x{height}")), "{width}x{height}: {err}");
    }
}

/// An area light that emits nothing, or whose corners leave no area to sample once placed (a tiny quad far from the
/// origin, whose corners round together in 32-bit floats; a huge one, whose area overflows), is an error at its
/// line, not a render-time error naming no file.
#[test]
fn area_lights_without_radiance_or_usable_area() {
    let quad = |origin: &str, u: &str, v: &str, radiance: &str| {
        format!("{SCENE}[[light]]\ntype = \"quad\"\norigin = {origin}\nu = {u}\nv = {v}\nradiance = {radiance}\n")
    };
    // SCENE has 6 lines: [[light]] is line 7, radiance line 12.
    let msg =
        check(toml_error(&quad("[0, 3, 0]", "[1, 0, 0]", "[0, 0, 1]", "0")), Path::new("scenes/bad.toml"), Some(12));
    assert!(msg.contains("radiance is 0"), "{msg}");
    for (origin, u, v) in
        [("[1000, 3, 0]", "[1e-5, 0, 0]", "[0, 0, 1e-5]"), ("[0, 3, 0]", "[1e20, 0, 0]", "[0, 0, 1e20]")]
    {
        let msg = check(toml_error(&quad(origin, u, v, "1")), Path::new("scenes/bad.toml"), Some(7));
        assert!(msg.contains("no usable area"), "{msg}");
    }
    let triangle = format!("{SCENE}[[light]]\ntype = \"triangle\"\ncorners = [[0, 3, 0], [1, 3, 0], [0, 3, 1]]\nradiance = 1\ntransform = {{ scale = 1e-4, translate = [1e6, 0, 0] }}\n");
    let msg = check(toml_error(&triangle), Path::new("scenes/bad.toml"), Some(7));
    assert!(msg.contains("no usable area"), "{msg}");
}

/// A Phong exponent beyond `MAX_PHONG_EXPONENT` (10^6) is refused at its line, in a scene file and in an MTL: far
/// beyond it `cos^ns` overflows and the lobe's light would silently be lost.
#[test]
fn phong_exponent_out_of_range() {
    for (value, ok) in [("1e6", true), ("1e7", false), ("-1", false), ("1e30", false)] {
        let text = SCENE.replace("type = \"diffuse\"", &format!("type = \"glossy\"\nns = {value}"));
        match Scene::from_toml_str(&text, Path::new("scenes/bad.toml")) {
            Ok(_) => assert!(ok, "ns {value} accepted"),
            Err(e) => {
                assert!(!ok, "ns {value} refused: {e}");
                assert!(check(e, Path::new("scenes/bad.toml"), Some(3)).contains("ns"));
            }
        }
    }
    let dir = temp_dir("phong_exponent_out_of_range");
    write(&dir, "m.mtl", "newmtl a\nKd 0.5 0.5 0.5\nNs 1e30\n");
    let obj = write(&dir, "m.obj", &format!("mtllib m.mtl\n{TRIANGLE}usemtl a\nf 1 2 3\n"));
    let msg = check(load_obj(&obj).expect_err("Ns 1e30 accepted"), &dir.join("m.mtl"), Some(3));
    assert!(msg.contains("Ns takes one finite number in [0, 1e6]"), "{msg}");
}

/// OBJ faces whose MTL has `Ke` but that have no area (degenerate faces, which no ray can hit) light nothing: the
/// material is not made a light, with a warning naming the OBJ, instead of a render-time error naming no file.
#[test]
fn emissive_faces_without_area_are_no_light() {
    let dir = temp_dir("emissive_faces_without_area_are_no_light");
    write(&dir, "m.mtl", "newmtl white\nKd 0.7 0.7 0.7\nnewmtl lamp\nKd 0 0 0\nKe 5 5 5\n");
    let text = format!("mtllib m.mtl\n{TRIANGLE}v 0 3 0\nusemtl white\nf 1 2 3\nusemtl lamp\nf 4 4 4\n");
    let obj = write(&dir, "m.obj", &text);
    let scene = load_scene(&obj).expect("a degenerate emitter is no error");
    assert_eq!(scene.lights.len(), 1, "only the bare OBJ's point light: {:?}", scene.lights);
    let warning = scene.warnings.iter().find(|w| w.contains("lamp")).expect("a warning about the lamp");
    assert!(warning.starts_with(&obj.display().to_string()) && warning.contains("no area"), "{warning}");
    raystream::render::Renderer::new(&scene).expect("the scene renders");
}

/// A finite but absurd lens is refused at its line rather than rendering every camera ray as a silent miss: an
/// aperture whose rim rays' lengths overflow, a focus distance whose focus points overflow or underflow. A large but
/// representable one is fine.
#[test]
fn lenses_whose_camera_rays_overflow() {
    let camera = |lens: &str| format!("{SCENE}[camera]\neye = [0, 0, 4]\nlook_at = [0, 0, 0]\n{lens}\n");
    for (lens, line) in [
        ("aperture = 1e30", 10),
        ("aperture = 0.1\nfocus_distance = 3e38", 11),
        ("aperture = 0.1\nfocus_distance = 1e-30", 11),
    ] {
        let msg = check(toml_error(&camera(lens)), Path::new("scenes/bad.toml"), Some(line));
        assert!(msg.contains("overflow"), "{lens}: {msg}");
    }
    Scene::from_toml_str(&camera("aperture = 1e6\nfocus_distance = 1e9"), Path::new("ok.toml")).expect("a wide lens");
}
