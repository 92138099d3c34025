//! Motion (issue 11 §1, camera motion blur of §2): camera paths, keyed transforms and mesh sequences in the scene
//! format, frames keyed in the sampler, and camera motion blur through a per-ray time.

use std::path::{Path, PathBuf};

use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::motion::{Animation, Deformations};
use raystream::scene::{default_scene, Scene, DEFAULT_SCENE_TOML};

fn parse(toml: &str) -> raystream::Result<Scene> {
    Scene::from_toml_str(toml, Path::new("motion.toml"))
}

fn parse_animated(toml: &str, dir: &Path) -> raystream::Result<(Scene, Animation)> {
    let path = dir.join("scene.toml");
    std::fs::write(&path, toml).unwrap();
    raystream::scene::load_animated(&path)
}

fn render(scene: &Scene, policy: &Policy, options: &RenderOptions) -> Vec<f32> {
    Renderer::new(scene).unwrap().render(policy, options).unwrap().image.rgb
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("raystream-motion-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The default scene's text with `[camera]` replaced by `camera` and `extra` added.
fn whitted_with(camera: &str, extra: &str) -> String {
    let text = DEFAULT_SCENE_TOML;
    let start = text.find("[camera]").unwrap();
    let end = text.find("[image]").unwrap();
    format!("{}{camera}\n{}{extra}", &text[..start], &text[end..])
}

/// A camera sliding sideways by `dx` over frames 0 to 1, and a shutter.
fn sliding(dx: f32, shutter: &str) -> String {
    whitted_with(
        &format!(
            "[camera]\nfov_y = 45\n[[camera.key]]\ntime = 0\neye = [0, 1.5, 2.5]\nlook_at = [0, 0.9, -3.5]\n\
             [[camera.key]]\ntime = 1\neye = [{dx}, 1.5, 2.5]\nlook_at = [{dx}, 0.9, -3.5]\n"
        ),
        &format!("\n[animation]\nshutter = {shutter}\n"),
    )
}

/// Render options for one axis of the determinism tests: square packets of `packet`, `threads`, `layout`, `kernel`.
fn options(
    packet: u32,
    threads: usize,
    layout: raystream::generate::PacketLayout,
    kernel: raystream::traverse::Kernel,
) -> RenderOptions {
    let packet = raystream::generate::PacketShape::new(packet, packet).unwrap();
    RenderOptions { packet, threads, layout, kernel, ..RenderOptions::default() }
}

fn small(mut scene: Scene, width: u32, height: u32, spp: u32) -> Scene {
    (scene.image.width, scene.image.height, scene.image.spp) = (width, height, spp);
    scene
}

/// A shutter over a camera that does not move adds nothing: no time dimension, the same image bit for bit, and a
/// still without motion renders as main always has (its frame key is the still's).
#[test]
fn a_static_scene_with_a_shutter_renders_identically_to_one_without() {
    let still = small(default_scene(), 40, 30, 4);
    let shuttered = small(parse(&whitted_with_shutter()).unwrap(), 40, 30, 4);
    let plan = Renderer::new(&shuttered).unwrap().plan().clone();
    assert!(!plan.effects.motion_blur && !plan.dimensions.iter().any(|d| d == "time"), "{plan:?}");
    let options = RenderOptions { threads: 1, ..RenderOptions::default() };
    assert!(render(&still, &Policy::RayType, &options) == render(&shuttered, &Policy::RayType, &options));
    // A keyed camera whose keys are all the same place is a still camera too.
    let same = small(parse(&sliding(0.0, "[0, 0.5]")).unwrap(), 40, 30, 4);
    assert!(!Renderer::new(&same).unwrap().plan().effects.motion_blur);
    assert!(render(&still, &Policy::RayType, &options) == render(&same, &Policy::RayType, &options));
}

fn whitted_with_shutter() -> String {
    format!("{DEFAULT_SCENE_TOML}\n[animation]\nshutter = [0.0, 0.5]\n")
}

/// Frames key the sampler: two frames of a still scene differ in their noise (not in what they show), a frame
/// differs from the still, and a scene that samples nothing (1 spp through pixel centres) is the same at every
/// frame.
#[test]
fn each_frame_has_its_own_noise() {
    let options = RenderOptions { threads: 1, ..RenderOptions::default() };
    let mut scene = small(default_scene(), 32, 24, 4);
    let still = render(&scene, &Policy::RayType, &options);
    scene.frame = Some(1);
    let one = render(&scene, &Policy::RayType, &options);
    scene.frame = Some(2);
    let two = render(&scene, &Policy::RayType, &options);
    assert!(still != one && one != two && still != two);
    let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
    assert!((mean(&one) - mean(&two)).abs() < 0.02 * mean(&one), "frames differ by more than noise");
    let mut centres = small(default_scene(), 32, 24, 1);
    let a = render(&centres, &Policy::RayType, &options);
    centres.frame = Some(7);
    assert!(a == render(&centres, &Policy::RayType, &options));
}

/// Camera blur keeps the image identical whatever the policy, packet size and layout, thread count and kernel,
/// with depth of field and antialiasing drawn beside the time.
#[test]
fn camera_blur_is_identical_across_policies_packets_layouts_threads_and_kernels() {
    let text = sliding(0.6, "[0, 1]").replace("fov_y = 45\n", "fov_y = 45\naperture = 0.05\n");
    let scene = small(parse(&text).unwrap(), 24, 18, 4);
    let renderer = Renderer::new(&scene).unwrap();
    let plan = renderer.plan();
    assert!(plan.effects.motion_blur && plan.effects.depth_of_field);
    assert_eq!(plan.dimensions, ["pixel", "lens", "time"]);
    assert!(plan.summary().contains("motion blur"), "{}", plan.summary());
    let mut still = scene.clone();
    still.camera_motion = None;
    identical_on_every_axis(&scene, &still);
}

/// The mean of `image` per pixel over `images`.
fn average(images: &[Vec<f32>]) -> Vec<f32> {
    let n = images.len() as f32;
    (0..images[0].len()).map(|i| images.iter().map(|im| im[i]).sum::<f32>() / n).collect()
}

/// The mean of 64 stills (`still_at` a time) at evenly spread times of `[open, close]`.
fn mean_of_stills(still_at: &dyn Fn(f32) -> Vec<f32>, open: f32, close: f32) -> Vec<f32> {
    let k = 64;
    average(&(0..k).map(|i| still_at(open + (close - open) * (i as f32 + 0.5) / k as f32)).collect::<Vec<_>>())
}

/// Asserts that `blurred` converges to the mean of stills (`still_at`, 64 over the shutter `[0, 1]`): their per-pixel
/// mean absolute difference is below `bound` times a mid-shutter still's (the spread, which must exceed `least`
/// for the test to mean anything), whole-image means agree within `mean_tolerance` (relative) when given, and the
/// negative control, stills over half the shutter, fails the same bound. Returns the stills' mean and the spread.
fn assert_converges_to_stills(
    blurred: &[f32],
    still_at: &dyn Fn(f32) -> Vec<f32>,
    least: f64,
    bound: f64,
    mean_tolerance: Option<f64>,
) -> (Vec<f32>, f64) {
    let expected = mean_of_stills(still_at, 0.0, 1.0);
    let mid = still_at(0.5);
    let (error, spread) = (mean_abs_difference(blurred, &expected), mean_abs_difference(&mid, &expected));
    eprintln!("blurred against the stills' mean: {error:.5}; a still at mid-shutter: {spread:.5}");
    assert!(spread > least, "the scene moves too little for the test to mean anything: {spread}");
    assert!(error < bound * spread, "the blurred render is {error} from the stills' mean (a still is {spread})");
    if let Some(tolerance) = mean_tolerance {
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        assert!((mean(blurred) - mean(&expected)).abs() < tolerance * mean(&expected));
    }
    let wrong = mean_abs_difference(blurred, &mean_of_stills(still_at, 0.0, 0.5));
    assert!(wrong > bound * spread, "a half shutter passes too: {wrong}");
    (expected, spread)
}

fn mean_abs_difference(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).sum::<f64>() / a.len() as f64
}

/// Camera motion blur converges to the average of stills at the times the shutter is open: a blurred render at
/// 256 spp against the mean of 64 stills at evenly spread times of the shutter (each at 64 spp), as the per-pixel
/// mean absolute difference, well below the difference either has from a still at mid-shutter. The negative control
/// (stills over half the shutter) must fail the same bound, so passing means the blur spans the shutter it says.
#[test]
fn a_camera_blurred_render_converges_to_the_average_of_stills_at_the_sampled_times() {
    // A diffuse scene (no glass, no mirror) so that nothing but pixel and time is sampled; the camera slides 0.5
    // units over the shutter: the spheres' edges smear over several pixels.
    let text = sliding(0.5, "[0, 1]")
        .replace("type = \"dielectric\"\nior = 1.5", "type = \"diffuse\"\nkd = 0.6")
        .replace("type = \"mirror\"\nkr = [0.90, 0.90, 0.90]", "type = \"diffuse\"\nkd = 0.3");
    let (width, height) = (32, 24);
    let blurred_scene = small(parse(&text).unwrap(), width, height, 256);
    let motion = blurred_scene.camera_motion.clone().unwrap();
    let options = RenderOptions { threads: 2, ..RenderOptions::default() };
    let blurred = render(&blurred_scene, &Policy::RayType, &options);
    let still_at = |t: f32| {
        let mut s = small(blurred_scene.clone(), width, height, 64);
        s.camera = motion.camera_at(t, &blurred_scene.camera);
        s.camera_motion = None;
        render(&s, &Policy::RayType, &options)
    };
    assert_converges_to_stills(&blurred, &still_at, 0.01, 0.15, Some(0.005));
}

/// Bad motion input is refused at its line with one line naming the file.
#[test]
fn bad_motion_input_is_refused_at_its_line() {
    let key = |t: &str, eye: &str, up: &str| {
        format!("[[camera.key]]\ntime = {t}\neye = {eye}\nlook_at = [0, 0.9, -3.5]\n{up}")
    };
    let camera = |keys: &[String]| format!("[camera]\n{}", keys.concat());
    let err = |text: String| parse(&text).unwrap_err().to_string();
    let one = camera(&[key("0", "[0, 1, 2]", "")]);
    assert_eq!(
        err(whitted_with(&one, "")),
        "motion.toml:11: a camera path needs at least 2 keys, not 1 (a still camera is [camera] eye and look_at)"
    );
    let backwards = camera(&[key("2", "[0, 1, 2]", ""), key("1", "[1, 1, 2]", "")]);
    assert_eq!(
        err(whitted_with(&backwards, "")),
        "motion.toml:16: camera key time 1 is not after the key before it (2)"
    );
    let nan = camera(&[key("0", "[0, 1, 2]", ""), key("nan", "[1, 1, 2]", "")]);
    assert!(err(whitted_with(&nan, "")).starts_with("motion.toml:16: "), "{}", err(whitted_with(&nan, "")));
    let zero_up = camera(&[key("0", "[0, 1, 2]", "up = [0, 0, 0]\n"), key("1", "[1, 1, 2]", "")]);
    assert_eq!(
        err(whitted_with(&zero_up, "")),
        "motion.toml:15: camera key: up is zero or parallel to the view direction"
    );
    let both = format!("[camera]\neye = [0, 1, 2]\n{}{}", key("0", "[0, 1, 2]", ""), key("1", "[1, 1, 2]", ""));
    assert_eq!(
        err(whitted_with(&both, "")),
        "motion.toml:11: a keyed camera takes eye and look_at from its [[camera.key]] tables, not from [camera]"
    );
    // Up turning through the view direction between two keys that are each fine.
    let flip = camera(&[key("0", "[0, 0.9, 2]", "up = [0, 1, 1]\n"), key("1", "[0, 0.9, 2]", "up = [0, -1, 1]\n")]);
    assert!(err(whitted_with(&flip, "")).contains("has no view at time"), "{}", err(whitted_with(&flip, "")));
    let shutter = whitted_with_shutter().replace("[0.0, 0.5]", "[0.5, 0.0]");
    assert!(err(shutter).contains("shutter [0.5, 0] must open no later than it closes"));
    let frames = format!("{DEFAULT_SCENE_TOML}\n[animation]\nframes = [5, 2]\n");
    assert!(err(frames).ends_with("frames [5, 2]: the first frame is after the last"));
    let scale = format!("{DEFAULT_SCENE_TOML}\n[[sphere.key]]\ntime = 0\nscale = 0\n[[sphere.key]]\ntime = 1\n");
    assert!(err(scale.clone()).contains("a keyed scale must be positive"), "{}", err(scale));
    let lone = format!("{DEFAULT_SCENE_TOML}\n[[sphere.key]]\ntime = 0\n");
    assert!(err(lone).contains("a keyed transform needs at least 2 keys, not 1"));
}

/// A keyed transform moves its entry's vertices, and the moved triangles are what a rebuilt renderer traces.
#[test]
fn keyed_transforms_pose_their_entry_at_each_frame() {
    let dir = temp_dir("keyed");
    let text = format!(
        "{DEFAULT_SCENE_TOML}\n[[sphere.key]]\ntime = 0\n[[sphere.key]]\ntime = 10\ntranslate = [1, 0, 0]\n\
         rotate = [0, 90, 0]\n"
    );
    let (mut scene, animation) = parse_animated(&text, &dir).unwrap();
    assert_eq!(animation.entries.len(), 1);
    let e = animation.entries[0].clone();
    let rest = scene.geometry.positions[e.positions.clone()].to_vec();
    assert!(!animation.pose(&mut scene, 0, &Deformations::default()), "frame 0 is the rest pose");
    assert!(animation.pose(&mut scene, 10, &Deformations::default()));
    let moved = &scene.geometry.positions[e.positions.clone()];
    let centre = |v: &[glam::Vec3]| v.iter().copied().sum::<glam::Vec3>() / v.len() as f32;
    // The glass sphere (last in the file, centre (-0.55, 1, -2.6)) turned 90 degrees about y and shifted by x.
    let expected = glam::Quat::from_rotation_y(std::f32::consts::FRAC_PI_2) * centre(&rest) + glam::Vec3::X;
    assert!((centre(moved) - expected).length() < 1e-3, "{} against {expected}", centre(moved));
    // Past the last key the pose holds.
    let at_ten = moved.to_vec();
    assert!(!animation.pose(&mut scene, 30, &Deformations::default()));
    assert!(scene.geometry.positions[e.positions.clone()] == at_ten[..]);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sheet(dy: f32, extra_vertex: bool) -> String {
    let mut s = format!("v 0 {dy} 0\nv 1 {dy} 0\nv 0 {dy} 1\nv 1 {dy} 1\nf 1 3 4\nf 1 4 2\n");
    if extra_vertex {
        s.push_str("v 5 5 5\nf 1 2 5\n");
    }
    s
}

/// A mesh sequence reads one OBJ per frame; every file must have the topology of the first, and the error names
/// the file that does not.
#[test]
fn mesh_sequences_deform_and_refuse_other_topologies_by_file() {
    let dir = temp_dir("sequence");
    for f in 1..=3 {
        std::fs::write(dir.join(format!("sheet.{f:03}.obj")), sheet(f as f32, false)).unwrap();
    }
    std::fs::write(dir.join("sheet.004.obj"), sheet(4.0, true)).unwrap();
    let text = |frames: &str| {
        format!(
            "{}\n[[mesh]]\npath = \"sheet.###.obj\"\nframes = {frames}\n\n[animation]\nframes = [2, 3]\n",
            DEFAULT_SCENE_TOML
        )
    };
    let (mut scene, animation) = parse_animated(&text("[1, 3]"), &dir).unwrap();
    let e = animation.entries[0].clone();
    // The still is posed at [animation]'s first frame: sheet.002.obj.
    assert!(scene.geometry.positions[e.positions.clone()].iter().all(|p| p.y == 2.0));
    let deformations = animation.load_sequences(1..6).unwrap();
    assert!(animation.pose(&mut scene, 3, &deformations));
    assert!(scene.geometry.positions[e.positions.clone()].iter().all(|p| p.y == 3.0));
    // Frame 5 is past the sequence's last file: the last holds.
    assert!(!animation.pose(&mut scene, 5, &deformations));
    assert_eq!(animation.sequence_files(1..6).len(), 3);
    // sheet.004.obj has an extra vertex.
    let (_, animation) = parse_animated(&text("[1, 4]"), &dir).unwrap();
    let e = animation.load_sequences(1..5).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("{}: 5 vertices and 3 triangles, but ", dir.join("sheet.004.obj").display())),
        "{e}"
    );
    assert!(e.contains("sheet.002.obj has 4 and 2"), "{e}");
    // A missing file.
    let (_, animation) = parse_animated(&text("[1, 9]"), &dir).unwrap();
    let e = animation.load_sequences(5..10).unwrap_err().to_string();
    assert!(e.contains("sheet.005.obj"), "{e}");
    // `#` without frames and frames without `#`.
    let e = parse_animated(&text("[1, 3]").replace("frames = [1, 3]\n", ""), &dir).unwrap_err().to_string();
    assert!(e.contains("has a `#` frame pattern but no `frames = [first, last]`"), "{e}");
    let e = parse_animated(&text("[1, 3]").replace("sheet.###.obj", "sheet.001.obj"), &dir).unwrap_err().to_string();
    assert!(e.contains("`frames` needs a mesh path with a `#` run"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shipped motion scenes load, and their animations say what moves.
#[test]
fn the_shipped_motion_scenes_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/motion");
    let (fly, animation) = raystream::scene::load_animated(&root.join("flythrough.toml")).unwrap();
    assert!(animation.camera.is_some() && !animation.geometry_moves());
    assert!(Renderer::new(&small(fly, 8, 6, 1)).unwrap().plan().effects.motion_blur);
    let (_, animation) = raystream::scene::load_animated(&root.join("wave.toml")).unwrap();
    assert_eq!(animation.entries.len(), 2);
    assert_eq!(animation.sequence_files(1..25).len(), 24);
    animation.load_sequences(1..25).unwrap();
    // The moving pool hall: three balls (two meshes each) move over its half-frame shutter, in 8 segments.
    let hall = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/motion/poolhall.toml");
    let (scene, animation) = raystream::scene::load_animated(&hall).unwrap();
    assert_eq!((animation.entries.len(), animation.shutter.segments), (6, 8));
    let sg = scene.shutter_geometry.as_ref().expect("the balls move over the shutter");
    assert_eq!(sg.positions.len(), 9);
    let renderer = Renderer::new(&small(scene.clone(), 8, 6, 1)).unwrap();
    let m = renderer.motion().expect("a motion BVH");
    // The cue ball's, the 9's and the 5's triangles (two meshes each), every one of which moves.
    assert_eq!(m.len(), 6624);
    assert!(renderer.plan().effects.motion_blur);
    // Only the balls' triangles move: every moving triangle's corners are vertices of a moving entry.
    let owned = |v: u32| animation.entries.iter().any(|e| e.positions.contains(&(v as usize)));
    assert!(m.ids().iter().all(|&t| scene.geometry.indices[t as usize].iter().all(|&v| owned(v))));
}

// ---------------------------------------------------------------------------------------------------------------
// Object motion blur (issue 11 §2): moving geometry met at each ray's time.

/// The default scene made diffuse (no glass, no mirror), its last sphere keyed to slide by `dx` over frames 0 to 1,
/// under `shutter`: only pixel and time are sampled, and the sliding sphere's edges smear over several pixels.
fn sliding_sphere(dx: f32, shutter: &str, diffuse: bool) -> String {
    let mut text = DEFAULT_SCENE_TOML.to_string();
    if diffuse {
        text = text
            .replace("type = \"dielectric\"\nior = 1.5", "type = \"diffuse\"\nkd = 0.6")
            .replace("type = \"mirror\"\nkr = [0.90, 0.90, 0.90]", "type = \"diffuse\"\nkd = 0.3");
    }
    format!(
        "{text}\n[[sphere.key]]\ntime = 0\n[[sphere.key]]\ntime = 1\ntranslate = [{dx}, 0, 0]\n\n[animation]\nshutter = {shutter}\n"
    )
}

/// `scene` with its moving geometry frozen at time `t` of its shutter: the still the blur averages over.
fn frozen_at(scene: &Scene, t: f32) -> Scene {
    let sg = scene.shutter_geometry.clone().expect("the scene moves over its shutter");
    let (k, s) = sg.times.place(t);
    let mut still = scene.clone();
    let lerp = |a: &[glam::Vec3], b: &[glam::Vec3]| {
        a.iter().zip(b).map(|(&p, &q)| raystream::bvh::motion::lerp(p, q, s)).collect::<Vec<_>>()
    };
    still.geometry.positions = lerp(&sg.positions[k], &sg.positions[k + 1]);
    still.geometry.normals =
        lerp(&sg.normals[k], &sg.normals[k + 1]).into_iter().map(|n| n.normalize_or_zero()).collect();
    still.shutter_geometry = None;
    still
}

/// Object motion blur converges to the average of stills at the times the shutter is open: a blurred render at
/// 256 spp against the mean of 64 stills (each at 64 spp) of the geometry frozen at evenly spread times, as the
/// per-pixel mean absolute difference, well below a still at mid-shutter's. The negative control (stills over half
/// the shutter) must fail the same bound, so passing means the blur spans the shutter it says.
#[test]
fn an_object_blurred_render_converges_to_the_average_of_stills_at_the_sampled_times() {
    let (width, height) = (32, 24);
    let scene = small(parse(&sliding_sphere(0.6, "[0, 1]", true)).unwrap(), width, height, 256);
    let renderer = Renderer::new(&scene).unwrap();
    assert!(renderer.plan().effects.motion_blur && renderer.plan().dimensions == ["pixel", "time"]);
    assert!(renderer.motion().is_some_and(|m| m.len() > 100), "the sphere's triangles move");
    let options = RenderOptions { threads: 2, ..RenderOptions::default() };
    let blurred = renderer.render(&Policy::RayType, &options).unwrap().image.rgb;
    let still_at = |t: f32| render(&small(frozen_at(&scene, t), width, height, 64), &Policy::RayType, &options);
    assert_converges_to_stills(&blurred, &still_at, 0.005, 0.2, None);
}

/// Geometry that moves but not while the shutter is open, or a closed shutter over moving geometry, draws no
/// time and renders bit for bit as the scene posed without motion.
#[test]
fn geometry_still_over_the_shutter_renders_as_without_motion() {
    let options = RenderOptions { threads: 1, ..RenderOptions::default() };
    // Keys from frame 2 on: over the still's shutter [0, 0.5] the sphere rests.
    let late = sliding_sphere(0.6, "[0, 0.5]", false)
        .replace("time = 0\n[[sphere.key]]\ntime = 1", "time = 2\n[[sphere.key]]\ntime = 3");
    let late = small(parse(&late).unwrap(), 40, 30, 4);
    assert!(late.shutter_geometry.is_none());
    let renderer = Renderer::new(&late).unwrap();
    assert!(!renderer.plan().effects.motion_blur && renderer.motion().is_none());
    let still = small(default_scene(), 40, 30, 4);
    assert!(
        render(&still, &Policy::RayType, &options) == renderer.render(&Policy::RayType, &options).unwrap().image.rgb
    );
    // A closed shutter over a moving sphere: the still at the shutter's instant, no time drawn.
    let closed = small(parse(&sliding_sphere(0.6, "[0, 0]", false)).unwrap(), 40, 30, 4);
    let renderer = Renderer::new(&closed).unwrap();
    assert!(!renderer.plan().dimensions.iter().any(|d| d == "time") && renderer.motion().is_none());
    assert!(
        render(&still, &Policy::RayType, &options) == renderer.render(&Policy::RayType, &options).unwrap().image.rgb
    );
}

/// With moving geometry, glass and a mirror (reflection, refraction and shadow rays all meet the moving sphere at
/// their path's time), the image is identical whatever the policy, packet size, layout, thread count, kernel and
/// SIMD path; and it is blurred (not the still at shutter open).
#[test]
fn object_blur_is_identical_across_policies_packets_threads_kernels_and_isas() {
    let scene = small(parse(&sliding_sphere(0.5, "[0, 1]", false)).unwrap(), 24, 18, 4);
    let plan = Renderer::new(&scene).unwrap().plan().clone();
    assert!(plan.effects.motion_blur && plan.effects.refraction && plan.effects.mirror_reflection);
    identical_on_every_axis(&scene, &frozen_at(&scene, 0.0));
    // A moving lamp: light samples and glossy children at each path's time, the same on every axis too.
    let lamp = small(parse(&lamp_over_floor(SLIDING_LAMP, "[0, 1]")).unwrap(), 24, 18, 4);
    identical_on_every_axis(&lamp, &frozen_at(&lamp, 0.0));
}

/// `scene` (which moves over its shutter) renders the same image whatever the policy, packet size, layout,
/// thread count, kernel and SIMD path, and that image is blurred (not `still`, the scene at shutter open).
fn identical_on_every_axis(scene: &Scene, still: &Scene) {
    use raystream::generate::PacketLayout;
    use raystream::traverse::Kernel;
    let mut renderer = Renderer::new(scene).unwrap();
    let reference = renderer.render(&Policy::Single, &options(1, 1, PacketLayout::Pixels, Kernel::Single)).unwrap();
    for isa in raystream::simd::Isa::available() {
        renderer.set_isa(isa).unwrap();
        for (policy, packet, threads, layout, kernel) in [
            (Policy::RayType, 8, 2, PacketLayout::Pixels, Kernel::Auto),
            (Policy::Runs, 4, 1, PacketLayout::Samples, Kernel::Packet),
            (Policy::RayType, 2, 2, PacketLayout::Samples, Kernel::WidePacket),
            (Policy::Runs, 16, 2, PacketLayout::Pixels, Kernel::Hybrid),
            (Policy::Single, 8, 2, PacketLayout::Pixels, Kernel::Wide),
        ] {
            let out = renderer.render(&policy, &options(packet, threads, layout, kernel)).unwrap();
            assert!(out.image.rgb == reference.image.rgb, "{isa} {policy:?} {packet} {threads} {layout} {kernel}");
        }
    }
    let unblurred = Renderer::new(still).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap();
    assert!(unblurred.image.rgb != reference.image.rgb);
}

/// A deforming grid (a wave running over it), its vertices at shutter open and close: at several times the
/// motion BVH answers as brute force over the grid interpolated at that time, including rays through its shared
/// vertices and edges (none slips through: the grid is closed under them), rays grazing along it, and rays with
/// a static hit in front of, behind and tied with the moving one.
#[test]
fn the_hard_cases_hold_on_a_moving_mesh_at_every_time() {
    use glam::Vec3;
    use raystream::bvh::{brute_force_intersect, MotionBvh, ShutterTimes, TriangleTest};
    use raystream::ray::{Hit, Ray};
    let n = 12;
    let height = |x: f32, z: f32, phase: f32| 0.3 * (2.0 * x + phase).sin() * (1.5 * z).cos();
    let grid = |phase: f32| {
        let v = |i: u32, j: u32| {
            let (x, z) = (i as f32 / n as f32 * 4.0 - 2.0, j as f32 / n as f32 * 4.0 - 2.0);
            Vec3::new(x, height(x, z, phase), z)
        };
        let mut tris = Vec::new();
        for i in 0..n {
            for j in 0..n {
                tris.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
                tris.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
            }
        }
        tris
    };
    for segments in [1, 3] {
        let times = ShutterTimes { open: 4.0, close: 4.5, segments };
        let keys: Vec<Vec<[Vec3; 3]>> = (0..=segments).map(|k| grid(k as f32 * 1.3)).collect();
        let ids: Vec<u32> = (0..keys[0].len() as u32).map(|i| 2 * i + 1).collect();
        let motion = MotionBvh::build(times, ids.clone(), keys);
        for step in 0..=8 {
            let t = 4.0 + 0.5 * step as f32 / 8.0;
            let at: Vec<[Vec3; 3]> = (0..motion.len()).map(|i| motion.corners_at(i, t)).collect();
            let reference = |ray: &Ray, best: Hit| {
                let h = brute_force_intersect(&at, ray, TriangleTest::Watertight);
                let h = if h.is_hit() { Hit { t: h.t, prim: ids[h.prim as usize] } } else { h };
                let better = h.t < best.t || (h.t == best.t && h.prim < best.prim);
                if h.is_hit() && better {
                    h
                } else {
                    best
                }
            };
            let mut rays = Vec::new();
            for tri in &at {
                for p in
                    [tri[0], tri[1], tri[2], (tri[0] + tri[1]) * 0.5, (tri[1] + tri[2]) * 0.5, (tri[0] + tri[2]) * 0.5]
                {
                    // From above, straight down through shared vertices and edges (interior ones are covered).
                    rays.push((
                        Ray { origin: p + Vec3::Y * 3.0, direction: -Vec3::Y, tnear: 0.0, tfar: f32::INFINITY },
                        p,
                    ));
                    // Slanted.
                    let d = Vec3::new(0.3, -1.0, 0.2);
                    rays.push((Ray { origin: p - d * 2.0, direction: d, tnear: 0.0, tfar: f32::INFINITY }, p));
                }
            }
            // Grazing along the grid's plane.
            for k in 0..50 {
                let z = -1.9 + 3.8 * k as f32 / 49.0;
                rays.push((
                    Ray { origin: Vec3::new(-3.0, 0.0, z), direction: Vec3::X, tnear: 0.0, tfar: f32::INFINITY },
                    Vec3::new(0.0, 0.0, z),
                ));
            }
            for (ray, p) in &rays {
                let hit = motion.intersect(ray, t, Hit::NONE);
                assert_eq!(hit, reference(ray, Hit::NONE), "segments {segments}, t {t}, ray {ray:?}");
                let inside = p.x.abs() < 1.999 && p.z.abs() < 1.999;
                if ray.direction.y != 0.0 && inside {
                    assert!(hit.is_hit(), "a ray through {p} slips through the grid at t {t}");
                }
                // A static hit in front wins, one behind loses, a tie goes to the lower index.
                if hit.is_hit() {
                    for best in [
                        Hit { t: hit.t * 0.5, prim: 0 },
                        Hit { t: hit.t * 2.0, prim: 0 },
                        Hit { t: hit.t, prim: 0 },
                        Hit { t: hit.t, prim: u32::MAX - 1 },
                    ] {
                        assert_eq!(motion.intersect(ray, t, best), reference(ray, best), "{ray:?} with {best:?}");
                    }
                }
            }
        }
    }
}

/// A mesh with vertices at shutter open and close (`shutter_close`) deforms over every frame's shutter; the
/// close mesh must have the open one's topology, and the error names it on one line.
#[test]
fn vertices_at_shutter_open_and_close_deform_a_mesh_and_refuse_other_topologies() {
    let dir = temp_dir("open-close");
    std::fs::write(dir.join("open.obj"), sheet(0.2, false)).unwrap();
    std::fs::write(dir.join("close.obj"), sheet(0.8, false)).unwrap();
    std::fs::write(dir.join("other.obj"), sheet(0.8, true)).unwrap();
    let text = |close: &str, shutter: &str| {
        format!(
            "{DEFAULT_SCENE_TOML}\n[[mesh]]\npath = \"open.obj\"\nshutter_close = \"{close}\"\n\n[animation]\nshutter = {shutter}\n"
        )
    };
    let (scene, animation) = parse_animated(&text("close.obj", "[0, 0.5]"), &dir).unwrap();
    let e = animation.entries[0].clone();
    let sg = scene.shutter_geometry.as_ref().expect("the sheet moves over the shutter");
    assert!(sg.positions[0][e.positions.clone()].iter().all(|p| p.y == 0.2));
    assert!(sg.positions[1][e.positions.clone()].iter().all(|p| p.y == 0.8));
    assert_eq!(sg.moving_triangles(&scene.geometry).len(), 2);
    assert_eq!(Renderer::new(&small(scene, 8, 6, 1)).unwrap().motion().map(|m| m.len()), Some(2));
    // A closed shutter: the open mesh.
    let (scene, _) = parse_animated(&text("close.obj", "[0, 0]"), &dir).unwrap();
    assert!(scene.shutter_geometry.is_none());
    assert!(scene.geometry.positions[e.positions.clone()].iter().all(|p| p.y == 0.2));
    let err = parse_animated(&text("other.obj", "[0, 0.5]"), &dir).unwrap_err().to_string();
    assert_eq!(
        err,
        format!(
            "{}: 5 vertices and 3 triangles, but {} has 4 and 2: the meshes of a sequence (or a mesh and its shutter_close) need the same topology",
            dir.join("other.obj").display(),
            dir.join("open.obj").display()
        )
    );
    assert!(!err.contains('\n'));
    let err = parse_animated(&text("missing.obj", "[0, 0.5]"), &dir).unwrap_err().to_string();
    assert!(err.contains("missing.obj") && !err.contains('\n'), "{err}");
    let segments = format!("{}motion_segments = 99\n", text("close.obj", "[0, 0.5]"));
    let err = parse_animated(&segments, &dir).unwrap_err().to_string();
    assert!(err.contains("motion_segments 99 is out of range: it must be 1..=16"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// ---------------------------------------------------------------------------------------------------------------
// Moving emitters: light samples at the shadow ray's time.

/// A glossy floor lit only by a small emissive quad 1.5 above it, facing down and out of the camera's view, keyed
/// by `keys` (`[[quad.key]]` tables) under `shutter`: the floor's lighting (and its glossy reflection, found by
/// light samples and glossy children both) is all the image shows.
fn lamp_over_floor(keys: &str, shutter: &str) -> String {
    format!(
        "background = [0, 0, 0]\n\
         [camera]\neye = [0, 0.5, 3]\nlook_at = [0, 0, 0]\nfov_y = 45\n\
         [image]\nwidth = 32\nheight = 24\nspp = 16\n\
         [render]\nlight_samples = 1\nglossy_samples = 1\n\
         [materials.floor]\ntype = \"glossy\"\nkd = 0.5\nks = 0.4\nns = 24\n\
         [materials.lamp]\ntype = \"diffuse\"\nkd = 0\nemission = 30\n\
         [[quad]]\norigin = [-3, 0, 3]\nu = [6, 0, 0]\nv = [0, 0, -6]\nmaterial = \"floor\"\n\
         [[quad]]\norigin = [-1.25, 1.5, -0.25]\nu = [0.5, 0, 0]\nv = [0, 0, 0.5]\nmaterial = \"lamp\"\n\
         {keys}\n[animation]\nshutter = {shutter}\n"
    )
}

/// The lamp sliding 2 to the right over frames 0 to 1.
const SLIDING_LAMP: &str = "[[quad.key]]\ntime = 0\n[[quad.key]]\ntime = 1\ntranslate = [2, 0, 0]\n";

/// A moving emitter lights the scene from where it is at each shadow ray's time: the blurred render (256 spp)
/// converges to the mean of 64 stills of the lamp frozen at evenly spread times of the shutter (64 spp each). Two
/// controls must fail the same bound: the lamp lighting from its frame-time pose all shutter long (what light
/// samples did before they took the ray's time), and stills over half the shutter.
#[test]
fn a_moving_emitter_lights_the_scene_at_each_rays_time() {
    let scene = parse(&lamp_over_floor(SLIDING_LAMP, "[0, 1]")).unwrap();
    let lights = raystream::light::Lights::new(&scene).unwrap();
    let Some(raystream::light::LightSource::Area(lamp)) = lights.sources.first() else { panic!("{lights:?}") };
    assert!(lamp.motion.as_ref().is_some_and(|m| m.ids.len() == 2), "the lamp's two triangles move");
    let renderer = Renderer::new(&small(scene.clone(), 32, 24, 256)).unwrap();
    assert!(renderer.plan().effects.motion_blur);
    let options = RenderOptions { threads: 2, ..RenderOptions::default() };
    let blurred = renderer.render(&Policy::RayType, &options).unwrap().image.rgb;
    let still_at = |t: f32| render(&small(frozen_at(&scene, t), 32, 24, 64), &Policy::RayType, &options);
    let (expected, spread) = assert_converges_to_stills(&blurred, &still_at, 0.005, 0.2, Some(0.01));
    // Control: the frame-time pose (the shutter opens at the frame's time) lighting the whole shutter.
    let frame_pose = mean_abs_difference(&still_at(0.0), &expected);
    assert!(frame_pose > 0.2 * spread, "lighting from the frame pose passes too: {frame_pose}");
}

/// A lamp that rests while the shutter is open is a still light, sampled as one: with nothing else moving the
/// render is the motionless scene's bit for bit; beside a moving sphere it has no shutter keys of its own.
#[test]
fn a_resting_emitter_with_an_open_shutter_renders_as_without_motion() {
    let options = RenderOptions { threads: 1, ..RenderOptions::default() };
    let late = SLIDING_LAMP.replace("time = 0\n", "time = 2\n").replace("time = 1\n", "time = 3\n");
    let resting = small(parse(&lamp_over_floor(&late, "[0, 1]")).unwrap(), 24, 18, 8);
    let still = small(parse(&lamp_over_floor("", "[0, 0]")).unwrap(), 24, 18, 8);
    assert!(resting.shutter_geometry.is_none());
    assert!(render(&resting, &Policy::RayType, &options) == render(&still, &Policy::RayType, &options));
    let sphere = "[[sphere]]\ncenter = [0.5, 0.3, 0.5]\nradius = 0.3\nmaterial = \"floor\"\n\
                  [[sphere.key]]\ntime = 0\n[[sphere.key]]\ntime = 1\ntranslate = [0.4, 0, 0]\n";
    let beside = parse(&lamp_over_floor(sphere, "[0, 1]")).unwrap();
    assert!(beside.shutter_geometry.is_some());
    let lights = raystream::light::Lights::new(&beside).unwrap();
    let Some(raystream::light::LightSource::Area(lamp)) = lights.sources.first() else { panic!("{lights:?}") };
    assert!(lamp.motion.is_none(), "the resting lamp is sampled as a still light");
}
