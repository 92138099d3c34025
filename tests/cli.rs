//! The `raystream` binary: what a user sees on good and bad input.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

fn raystream(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_raystream")).args(args).output().expect("the binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("cli", name)
}

/// Asserts a clean failure: non-zero exit, a one-line error naming `needle`, no panic, no output file.
fn assert_clean_failure(out: &Output, needle: &str, output_file: &std::path::Path) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "should fail: {stderr}");
    assert!(!stderr.contains("panicked"), "panicked: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "one error line expected: {stderr}");
    assert!(errors[0].contains(needle), "error should name {needle}: {stderr}");
    assert!(!output_file.exists(), "no output file may be left behind");
}

/// Exit status of a run whose work failed (a bad file or setting).
const FAILURE: i32 = 1;
/// Exit status of arguments that do not parse (clap's convention).
const USAGE: i32 = 2;

/// Asserts that a run failed before doing any work: exit status `code`, exactly one `error` line on stderr, which
/// contains `needle` (and never names a temporary file), no panic, nothing on stdout (the `load` line comes after
/// loading, so an empty stdout means the scene was never loaded), and none of `outputs` written.
fn assert_fails_before_work(out: &Output, code: i32, needle: &str, outputs: &[&std::path::Path]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(code), "exit status; stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panicked: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "one error line expected: {stderr}");
    assert!(errors[0].contains(needle), "error should contain `{needle}`: {stderr}");
    assert!(!errors[0].contains(".tmp"), "the error names a temporary file: {stderr}");
    assert_eq!(stdout, "", "work was done before the error: {stderr}");
    for file in outputs {
        assert!(!file.exists(), "{} was written", file.display());
    }
}

/// Runs `raystream trace SCENE --rays RAYS --hits HITS EXTRA...`.
fn trace(scene: &std::path::Path, rays: &std::path::Path, hits: &std::path::Path, extra: &[&str]) -> Output {
    let (scene, rays, hits) = (scene.to_str().unwrap(), rays.to_str().unwrap(), hits.to_str().unwrap());
    raystream(&[&["trace", scene, "--rays", rays, "--hits", hits][..], extra].concat())
}

#[test]
fn trace_kernel_and_isa_are_checked_before_work() {
    let dir = temp_dir("trace-kernel-isa");
    let (obj, rays) = triangle_and_rays(&dir);
    let hits = dir.join("h.bin");
    let run = |extra: &[&str]| trace(&obj, &rays, &hits, extra);
    for kernel in ["hybrid", "wide-packet"] {
        let out = run(&["--kernel", kernel]);
        assert!(out.status.success(), "--kernel {kernel}: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::remove_file(&hits).unwrap();
    }
    let out = run(&["--kernel", "simd"]);
    assert_fails_before_work(&out, USAGE, "unknown kernel `simd`", &[&hits]);
    let out = run(&["--isa", "neon9"]);
    assert_fails_before_work(&out, USAGE, "unknown ISA 'neon9'", &[&hits]);
    let bad_env = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["trace", obj.to_str().unwrap(), "--rays", rays.to_str().unwrap(), "--hits", hits.to_str().unwrap()])
        .env("RAYSTREAM_ISA", "avx9")
        .output()
        .unwrap();
    assert_fails_before_work(&bad_env, FAILURE, "RAYSTREAM_ISA: unknown ISA 'avx9'", &[&hits]);
    // Every path: run where this CPU has it (and named in the summary), refused before work where it does not.
    for isa in raystream::simd::Isa::ALL {
        let out = run(&["--isa", isa.name()]);
        if isa.is_supported() {
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "{isa}: {}", String::from_utf8_lossy(&out.stderr));
            assert!(stdout.contains(&format!("kernel wide/{isa} (BVH8)")), "{stdout}");
            std::fs::remove_file(&hits).unwrap();
        } else {
            assert_fails_before_work(&out, FAILURE, &format!("this CPU cannot run the {isa} path"), &[&hits]);
        }
    }
}

#[test]
fn render_names_its_kernel_and_isa_and_refuses_what_it_cannot_run() {
    let dir = temp_dir("render-kernel-isa");
    let png = dir.join("out.png");
    let render = |extra: &[&str]| {
        raystream(&[&["render", "--width", "16", "--height", "12", "-o", png.to_str().unwrap()][..], extra].concat())
    };
    let out = render(&["--isa", "sse9"]);
    assert_fails_before_work(&out, USAGE, "unknown ISA 'sse9'", &[&png]);
    let mut images = Vec::new();
    let stats = dir.join("stats.json");
    // `auto` names the kernel that ran, in the summary and in the statistics: the hybrid for packets of 4x4 and
    // more, the single-ray BVH8 kernel for 2x2 and 1x1 packets and for the single policy.
    for (args, label, json) in [
        (&["--kernel", "auto"][..], "kernel hybrid/scalar,", "hybrid"),
        (&[][..], "kernel hybrid/scalar,", "hybrid"),
        (&["--packet", "4x4"][..], "kernel hybrid/scalar,", "hybrid"),
        (&["--packet", "16x16"][..], "kernel hybrid/scalar,", "hybrid"),
        (&["--packet", "2x2"][..], "kernel wide/scalar,", "wide"),
        (&["--packet", "1x1"][..], "kernel wide/scalar,", "wide"),
        (&["--policy", "single"][..], "kernel wide/scalar,", "wide"),
        (&["--policy", "runs"][..], "kernel hybrid/scalar,", "hybrid"),
        (&["--layout", "samples", "--spp", "4"][..], "kernel hybrid/scalar,", "hybrid"),
        (&["--kernel", "wide"][..], "kernel wide/scalar,", "wide"),
        (&["--kernel", "packet"][..], "kernel packet,", "packet"),
        (&["--kernel", "wide-packet"][..], "kernel wide-packet/scalar,", "wide-packet"),
        (&["--kernel", "hybrid", "--policy", "single"][..], "kernel hybrid/scalar,", "hybrid"),
    ] {
        let out = render(&[args, &["--isa", "scalar", "--stats", stats.to_str().unwrap()]].concat());
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let line = stdout.lines().find(|l| l.starts_with("render ")).expect("a render line");
        assert!(line.contains(label), "{args:?}: {line}");
        assert!(!line.contains("auto"), "{args:?}: {line}");
        let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        assert_eq!(report["kernel"], json, "{args:?}");
        if !args.contains(&"--spp") {
            images.push(std::fs::read(&png).unwrap());
        }
    }
    assert!(images.iter().all(|i| *i == images[0]), "the kernel changed the image");
}

/// `trace --kernel auto` resolves by the ray set, before the timed trace, and names what ran: the hybrid for
/// packets of at least 16 rays whose directions mostly share their signs, the single-ray BVH8 kernel for smaller
/// packets and for rays of mixed directions.
#[test]
fn trace_auto_names_the_kernel_the_rays_get() {
    let dir = temp_dir("trace-auto");
    let obj = common::write(&dir, "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let (rays, hits) = (dir.join("rays.bin"), dir.join("hits.bin"));
    let inf = f32::INFINITY;
    // 32 rays down onto the triangle, then the same with every other ray pointing up (mixed signs in z).
    let down: Vec<[f32; 8]> = (0..32).map(|i| [0.01 * i as f32, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, inf]).collect();
    let mixed: Vec<[f32; 8]> =
        (0..32).map(|i| [0.01 * i as f32, 0.2, 1.0, 0.0, 0.0, if i % 2 == 0 { -1.0 } else { 1.0 }, 0.0, inf]).collect();
    for (set, args, label) in [
        (&down, &["--isa", "scalar"][..], "kernel hybrid/scalar 16 "),
        (&down, &["--isa", "scalar", "--packet", "64"][..], "kernel hybrid/scalar 64 "),
        (&down, &["--isa", "scalar", "--packet", "4"][..], "kernel wide/scalar (BVH8)"),
        (&down, &["--isa", "scalar", "--packet", "1"][..], "kernel wide/scalar (BVH8)"),
        (&mixed, &["--isa", "scalar"][..], "kernel wide/scalar (BVH8)"),
    ] {
        ray_file(&rays, set);
        let out = trace(&obj, &rays, &hits, args);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let line = stdout.lines().find(|l| l.starts_with("trace ")).expect("a trace line");
        assert!(line.contains(label), "{args:?}: {line}");
        let hit = if set == &down { 32 } else { 16 };
        assert!(line.contains(&format!("32 rays, {hit} hits")), "{line}");
    }
}

/// Rays as a ray file: 8 little-endian f32 each.
fn ray_file(path: &std::path::Path, rays: &[[f32; 8]]) {
    let bytes: Vec<u8> = rays.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// A unit triangle in the z = 0 plane, and a ray file of two rays down onto it, in `dir`.
fn triangle_and_rays(dir: &std::path::Path) -> (PathBuf, PathBuf) {
    let obj = common::write(dir, "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let rays = dir.join("rays.bin");
    let down = [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, f32::INFINITY];
    ray_file(&rays, &[down, down]);
    (obj, rays)
}

#[test]
fn renders_the_default_scene_to_png_and_exr() {
    let dir = temp_dir("default");
    for name in ["out.png", "out.exr"] {
        let path = dir.join(name);
        let out = raystream(&["render", "-o", path.to_str().unwrap(), "--width", "64", "--height", "48"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("Mrays/s") && stdout.contains("shadow"), "summary: {stdout}");
    }
}

#[test]
fn missing_scene_file_is_a_clean_error() {
    let dir = temp_dir("missing");
    let output = dir.join("out.png");
    let out = raystream(&["render", "no/such/scene.toml", "-o", output.to_str().unwrap()]);
    assert_clean_failure(&out, "no/such/scene.toml", &output);
}

#[test]
fn malformed_scene_names_file_and_line() {
    let dir = temp_dir("malformed");
    let scene = dir.join("bad.toml");
    std::fs::write(&scene, "[camera]\neye = [0, 1, 2]\nlook_at = [0, 0, 0]\nbogus_key = 3\n").unwrap();
    let output = dir.join("out.png");
    let out = raystream(&["render", scene.to_str().unwrap(), "-o", output.to_str().unwrap()]);
    assert_clean_failure(&out, &format!("{}:4", scene.display()), &output);
}

#[test]
fn out_of_range_face_index_names_file_and_line() {
    let dir = temp_dir("faceindex");
    let obj = dir.join("bad.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n").unwrap();
    let output = dir.join("out.exr");
    let out = raystream(&["render", obj.to_str().unwrap(), "-o", output.to_str().unwrap()]);
    assert_clean_failure(&out, &format!("{}:4", obj.display()), &output);
}

#[test]
fn zero_and_absurd_image_sizes_are_refused_at_argument_parsing() {
    let dir = temp_dir("sizes");
    let output = dir.join("out.png");
    let o = output.to_str().unwrap();
    for (w, h, needle) in [
        ("0", "10", "invalid value '0' for '--width <W>': must be 1..=16384"),
        ("10", "0", "invalid value '0' for '--height <H>': must be 1..=16384"),
        ("100000", "100000", "invalid value '100000' for '--width <W>': must be 1..=16384"),
        ("100000000", "10", "invalid value '100000000' for '--width <W>': must be 1..=16384"),
    ] {
        let out = raystream(&["render", "-o", o, "--width", w, "--height", h]);
        assert_fails_before_work(&out, USAGE, needle, &[&output]);
    }
    let out = raystream(&["render", "-o", o, "--spp", "0"]);
    assert_fails_before_work(&out, USAGE, "invalid value '0' for '--spp <N>': must be 1..=65536", &[&output]);
    // Each side within its limit, the product not: with all three given, that is known before loading too.
    let out =
        raystream(&["render", "scenes/bunny.toml", "-o", o, "--width", "16384", "--height", "16384", "--spp", "2"]);
    let needle = "16384x16384 pixels at 2 spp is 536870912 samples, more than the limit of 268435456";
    assert_fails_before_work(&out, FAILURE, needle, &[&output]);
}

#[test]
fn unknown_output_extension_is_refused_before_rendering() {
    let dir = temp_dir("ext");
    let output = dir.join("out.bmp");
    let out = raystream(&["render", "-o", output.to_str().unwrap()]);
    assert_clean_failure(&out, "out.bmp", &output);
}

#[test]
fn unwritable_output_is_a_clean_error() {
    let output = PathBuf::from("/nonexistent-dir/raystream/out.png");
    let out = raystream(&["render", "-o", output.to_str().unwrap(), "--width", "8", "--height", "8"]);
    assert_clean_failure(&out, "/nonexistent-dir/raystream", &output);
}

#[test]
fn output_paths_are_checked_before_loading() {
    let dir = temp_dir("outputs");
    let image = dir.join("out.png");
    // A folder that does not exist (made under the test's own folder, so that nothing on the machine can create it).
    let missing = dir.join("no").join("such").join("dir");
    let m = missing.display();
    let (img, stats) = (image.to_str().unwrap(), missing.join("s.json"));
    let out = raystream(&["render", "-o", missing.join("out.png").to_str().unwrap()]);
    assert_fails_before_work(&out, FAILURE, &format!("{m}/out.png: the folder {m} does not exist"), &[]);
    // The statistics file is checked before the render, so no image is written either, and the error names the
    // file asked for, not the temporary it is written through.
    let out = raystream(&["render", "-o", img, "--stats", stats.to_str().unwrap()]);
    assert_fails_before_work(&out, FAILURE, &format!("{m}/s.json: the folder {m} does not exist"), &[&image]);
    let out = raystream(&["render", "-o", dir.to_str().unwrap()]);
    assert_fails_before_work(&out, FAILURE, "is a folder; give a file name", &[]);
    let bmp = dir.join("out.bmp");
    let out = raystream(&["render", "-o", bmp.to_str().unwrap()]);
    assert_fails_before_work(&out, FAILURE, "the file name must end in .exr or .png", &[&bmp]);
    let out = raystream(&["render", "-o", img, "--stats", img]);
    assert_fails_before_work(&out, FAILURE, "--stats and -o name the same file", &[&image]);

    // A statistics file over the scene would destroy it.
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, raystream::scene::DEFAULT_SCENE_TOML).unwrap();
    let dotted = dir.join(".").join("scene.toml");
    let out = raystream(&["render", scene.to_str().unwrap(), "-o", img, "--stats", dotted.to_str().unwrap()]);
    assert_fails_before_work(&out, FAILURE, "--stats and the scene name the same file", &[&image]);
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), raystream::scene::DEFAULT_SCENE_TOML);

    let (obj, rays) = triangle_and_rays(&dir);
    let out = trace(&obj, &rays, &missing.join("h.bin"), &[]);
    assert_fails_before_work(&out, FAILURE, &format!("{m}/h.bin: the folder {m} does not exist"), &[]);
    let hits = dir.join("h.bin");
    let out = trace(&dir.join("missing.obj"), &rays, &hits, &[]);
    assert_fails_before_work(&out, FAILURE, "missing.obj: No such file", &[&hits]);
}

#[test]
fn trace_refuses_to_write_its_answers_over_its_inputs() {
    let dir = temp_dir("trace-same");
    let (obj, rays) = triangle_and_rays(&dir);
    let original = std::fs::read(&rays).unwrap();
    let link = dir.join("link.bin");
    std::os::unix::fs::symlink(&rays, &link).unwrap();
    let sub = dir.join("sub");
    std::fs::create_dir_all(&sub).unwrap();
    let spellings = [rays.clone(), dir.join(".").join("rays.bin"), sub.join("..").join("rays.bin"), link.clone()];
    for hits in &spellings {
        let out = trace(&obj, &rays, hits, &[]);
        assert_fails_before_work(&out, FAILURE, "--hits and --rays name the same file", &[]);
        // The same through the link on the --rays side.
        let out = trace(&obj, &link, hits, &[]);
        assert_fails_before_work(&out, FAILURE, "--hits and --rays name the same file", &[]);
    }
    assert_eq!(std::fs::read(&rays).unwrap(), original, "the ray file was changed");
    let out = trace(&obj, &rays, &obj, &[]);
    assert_fails_before_work(&out, FAILURE, "--hits and the scene name the same file", &[]);
    let hits = dir.join("h.bin");
    let out = trace(&obj, &obj, &hits, &[]);
    assert_fails_before_work(&out, FAILURE, "--rays and the scene name the same file", &[&hits]);
    assert!(std::fs::read_to_string(&obj).unwrap().starts_with("v 0 0 0"));
}

#[test]
fn trace_packet_and_repeat_are_checked_at_argument_parsing() {
    let dir = temp_dir("trace-args");
    let (obj, rays) = triangle_and_rays(&dir);
    let hits = dir.join("h.bin");
    let run = |extra: &[&str]| trace(&obj, &rays, &hits, extra);
    for (packet, needle) in [
        ("0", "invalid value '0' for '--packet <N>': must be 1..=256"),
        ("257", "invalid value '257' for '--packet <N>': must be 1..=256"),
        ("-3", "unexpected argument '-3'"),
    ] {
        let out = run(&["--kernel", "packet", "--packet", packet]);
        assert_fails_before_work(&out, USAGE, needle, &[&hits]);
    }
    let out = run(&["--repeat", "0"]);
    assert_fails_before_work(&out, USAGE, "invalid value '0' for '--repeat <N>': must be at least 1", &[&hits]);
    // The bounds themselves are accepted.
    for packet in ["1", "256"] {
        let out = run(&["--kernel", "packet", "--packet", packet, "--repeat", "2"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(String::from_utf8_lossy(&out.stdout).contains("2 rays, 2 hits"));
    }
    // An empty ray file is refused before the scene is loaded.
    let empty = dir.join("empty.bin");
    std::fs::write(&empty, b"").unwrap();
    let out = trace(&obj, &empty, &dir.join("h2.bin"), &[]);
    assert_fails_before_work(&out, FAILURE, "empty.bin: holds no rays", &[]);
}

#[test]
fn packet_shapes_that_overflow_or_exceed_a_packet_are_refused() {
    let dir = temp_dir("packets");
    let output = dir.join("out.png");
    let o = output.to_str().unwrap();
    for (packet, needle) in [
        // 65536 * 65536 wraps a u32 to 0.
        ("65536x65536", "65536x65536 is 4294967296 rays, more than the 256 a packet holds"),
        ("17x16", "17x16 is 272 rays, more than the 256 a packet holds"),
        ("0x8", "0x8 has a side of 0"),
        ("8", "'8' is not WxH"),
        ("64x4", "64x4 has a side longer than a tile's 32 pixels"),
    ] {
        let out = raystream(&["render", "-o", o, "--packet", packet]);
        assert_fails_before_work(
            &out,
            USAGE,
            &format!("invalid value '{packet}' for '--packet <WxH>': {needle}"),
            &[&output],
        );
    }
}

#[test]
fn non_square_packets_render_the_same_image() {
    let dir = temp_dir("nonsquare");
    let render = |packet: &str, policy: &str| {
        let path = dir.join(format!("{packet}-{policy}.exr"));
        let out = raystream(&[
            "render",
            "-o",
            path.to_str().unwrap(),
            "--width",
            "40",
            "--height",
            "30",
            "--spp",
            "2",
            "--packet",
            packet,
            "--policy",
            policy,
            "-q",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        std::fs::read(path).unwrap()
    };
    let reference = render("8x8", "ray-type");
    for packet in ["3x5", "32x8", "1x32", "7x1", "16x16"] {
        for policy in ["ray-type", "runs", "single"] {
            assert!(render(packet, policy) == reference, "--packet {packet} --policy {policy} changed the image");
        }
    }
}

#[test]
fn trace_counts_invalid_rays_and_answers_them_as_misses() {
    let dir = temp_dir("invalid-rays");
    let obj = common::write(&dir, "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let (inf, nan) = (f32::INFINITY, f32::NAN);
    let rays = dir.join("rays.bin");
    ray_file(
        &rays,
        &[
            [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, inf],  // valid, hits at t = 1
            [nan, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, inf],  // NaN origin
            [0.2, 0.2, 1.0, 0.0, 0.0, nan, 0.0, inf],   // NaN direction
            [inf, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, inf],  // infinite origin
            [0.2, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0, inf],   // zero direction
            [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, 2.0, 1.5],  // tnear > tfar
            [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, -5.0, inf], // tnear < 0: behind the origin
            [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, nan, inf],  // NaN tnear
            [0.2, 0.2, 1.0, 0.0, 0.0, -1.0, 0.0, nan],  // NaN tfar
            [0.2, 0.2, -1.0, 0.0, 0.0, 1.0, 0.5, 1.0],  // valid, hits at t = 1 (the end of the interval)
        ],
    );
    let hits = dir.join("hits.bin");
    for kernel in ["single", "packet", "wide", "auto"] {
        for occluded in [false, true] {
            let mut args = vec!["--kernel", kernel, "--packet", "4"];
            if occluded {
                args.push("--occluded");
            }
            let out = trace(&obj, &rays, &hits, &args);
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(
                stdout.contains("read  10 rays from") && stdout.contains("8 invalid (answered as misses)"),
                "{stdout}"
            );
            let bytes = std::fs::read(&hits).unwrap();
            if occluded {
                assert_eq!(bytes, [1, 0, 0, 0, 0, 0, 0, 0, 0, 1], "{kernel}");
                assert!(stdout.contains("10 rays, 2 occluded"), "{stdout}");
            } else {
                let answers: Vec<(f32, u32)> = bytes
                    .chunks_exact(8)
                    .map(|b| {
                        (f32::from_le_bytes(b[..4].try_into().unwrap()), u32::from_le_bytes(b[4..].try_into().unwrap()))
                    })
                    .collect();
                let miss = (inf, u32::MAX);
                assert_eq!(answers, [(1.0, 0), miss, miss, miss, miss, miss, miss, miss, miss, (1.0, 0)], "{kernel}");
                assert!(stdout.contains("10 rays, 2 hits"), "{stdout}");
            }
        }
    }
    // All valid: said so.
    let (obj, rays) = triangle_and_rays(&dir);
    let out = trace(&obj, &rays, &hits, &[]);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("read  2 rays from")
            && String::from_utf8_lossy(&out.stdout).contains("all valid")
    );
}

/// The machine's hardware threads, as the CLI caps `--threads` at them.
fn hardware_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[test]
fn threads_are_capped_with_a_warning_and_recorded_as_used() {
    let dir = temp_dir("threads");
    let (image, json) = (dir.join("out.png"), dir.join("stats.json"));
    let cap = hardware_threads();
    let render = |threads: &str| {
        let _ = std::fs::remove_file(&json);
        let out = raystream(&[
            "render",
            "-o",
            image.to_str().unwrap(),
            "--width",
            "16",
            "--height",
            "16",
            "--threads",
            threads,
            "--stats",
            json.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let file = raystream::stats::StatsFile::read(&json).unwrap();
        (
            String::from_utf8_lossy(&out.stderr).into_owned(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            file.threads,
        )
    };
    let (stderr, stdout, used) = render("10000");
    assert_eq!(
        stderr.trim_end(),
        format!("warning: --threads 10000 is more than the {cap} hardware threads of this machine; using {cap}")
    );
    assert_eq!(used, cap);
    let on_cap = if cap == 1 { "1 thread".to_string() } else { format!("{cap} threads") };
    assert!(stdout.contains(&format!(", {on_cap}: ")), "{stdout}");
    // 0 asks for one per core; the file records how many that was.
    let (stderr, _, used) = render("0");
    assert_eq!((stderr.as_str(), used), ("", cap));
    let (stderr, _, used) = render("1");
    assert_eq!((stderr.as_str(), used), ("", 1));

    let (obj, rays) = triangle_and_rays(&dir);
    let hits = dir.join("h.bin");
    let out = trace(&obj, &rays, &hits, &["--threads", "10000"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(&format!("using {cap}")));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("{on_cap}: ")));
}

#[test]
fn the_default_summary_is_compact_and_verbose_adds_the_table() {
    let dir = temp_dir("summary");
    let image = dir.join("out.png");
    let run = |extra: &[&str]| {
        let out = raystream(
            &[&["render", "-o", image.to_str().unwrap(), "--width", "32", "--height", "24"][..], extra].concat(),
        );
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let plain = run(&[]);
    let lines: Vec<&str> = plain.lines().collect();
    // load, build, the render plan's two lines, render, the header, one line per ray type with rays (all four in
    // the default scene), wrote.
    assert_eq!(lines.len(), 11, "{plain}");
    assert!(
        lines[0].starts_with("load ") && lines[1].starts_with("build ") && lines[4].starts_with("render "),
        "{plain}"
    );
    assert!(lines[2].starts_with("plan   effects on: mirror reflection, refraction; off: "), "{plain}");
    assert!(lines[3].starts_with("plan   sampled: 1 spp, nothing else"), "{plain}");
    // The deepest bounce, which the per-depth table below must agree with.
    let deepest: u32 = lines[4].rsplit_once("Mrays/s, depths 0-").expect("depths reached").1.parse().unwrap();
    for (line, kind) in lines[6..10].iter().zip(["primary", "shadow", "reflection", "refraction"]) {
        assert!(line.starts_with(kind), "{plain}");
    }
    assert_eq!(lines[10], format!("wrote {}", image.display()));
    assert!(!plain.contains("depth type"), "the per-depth table is for -v: {plain}");

    for flag in ["-v", "--verbose", "--count"] {
        let verbose = run(&[flag]);
        assert!(verbose.contains("depth type"), "{flag}: {verbose}");
        // Rows for the depths reached, and none beyond.
        let depths: Vec<u32> = verbose.lines().filter_map(|l| l.split_whitespace().next()?.parse().ok()).collect();
        assert_eq!(depths.iter().max(), Some(&deepest), "{flag}: {verbose}");
        assert_eq!(depths.iter().min(), Some(&0), "{flag}: {verbose}");
        assert!(verbose.starts_with("load "), "{flag}: {verbose}");
    }
    let out = raystream(&["render", "-o", image.to_str().unwrap(), "-v", "-q"]);
    assert_fails_before_work(&out, USAGE, "'--verbose' cannot be used with '--quiet'", &[]);
    assert_eq!(run(&["-q"]), "");
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    let dir = temp_dir("pipe");
    let image = dir.join("out.png");
    let mut child = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["render", "-o", image.to_str().unwrap(), "--width", "16", "--height", "16"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away, like `| head -0`
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && !stderr.contains("panicked"), "{stderr}");
    assert!(image.exists());
}

/// The synopsis of `command` in README.md's command-line section, whitespace collapsed.
fn readme_synopsis(command: &str) -> String {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let section = &readme[readme.find("## The command line").expect("a command-line section")..];
    let block = section.split("```text\n").nth(1).and_then(|b| b.split("```").next()).expect("a text block");
    let mut entries: Vec<String> = Vec::new();
    for line in block.lines() {
        if line.starts_with("raystream ") {
            entries.push(line.to_string());
        } else if let Some(last) = entries.last_mut() {
            last.push(' ');
            last.push_str(line);
        }
    }
    let prefix = format!("raystream {command} ");
    let entry = entries.iter().find(|e| e.starts_with(&prefix)).unwrap_or_else(|| panic!("no {command} in README"));
    entry.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// An option as `-h` lists it: short name, long name, value name.
type HelpOption = (Option<String>, String, Option<String>);

/// From `raystream COMMAND -h`: the usage, whitespace collapsed, and each option.
fn help_of(command: &str) -> (String, Vec<HelpOption>) {
    let out = raystream(&[command, "-h"]); // the short help: one line per option
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).unwrap();
    let usage = help.split("Usage: ").nth(1).unwrap().split("\n\n").next().unwrap();
    let usage = usage.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut options = Vec::new();
    for line in help.lines().map(str::trim_start).filter(|l| l.starts_with('-')) {
        let mut words = line.split_whitespace();
        let first = words.next().unwrap();
        let (short, long) = match first.strip_suffix(',') {
            Some(short) => (Some(short.to_string()), words.next().unwrap().to_string()),
            None => (None, first.to_string()),
        };
        let value = words.next().and_then(|w| w.strip_prefix('<')?.strip_suffix('>')).map(str::to_string);
        if long != "--help" {
            options.push((short, long, value));
        }
    }
    (usage, options)
}

#[test]
fn readme_synopsis_is_the_help_usage_and_names_every_option() {
    for command in ["render", "trace", "accuracy", "bench", "merge"] {
        let (usage, options) = help_of(command);
        assert_eq!(readme_synopsis(command), usage, "README and `{command} --help` differ");
        let tokens: Vec<&str> = usage
            .split_whitespace()
            .map(|t| t.trim_end_matches("...").trim_matches(|c| c == '[' || c == ']'))
            .filter(|t| !t.is_empty())
            .collect();
        for (short, long, value) in &options {
            let at = tokens
                .iter()
                .position(|t| t == long || Some(*t) == short.as_deref())
                .unwrap_or_else(|| panic!("`{command} --help` has {long}, the synopsis does not: {usage}"));
            if let Some(value) = value {
                assert_eq!(tokens.get(at + 1), Some(&value.as_str()), "{command} {long}: value name in {usage}");
            }
        }
        for flag in tokens.iter().filter(|t| t.starts_with('-')) {
            assert!(
                options.iter().any(|(s, l, _)| l == flag || s.as_deref() == Some(*flag)),
                "the synopsis of {command} names {flag}, which --help does not have"
            );
        }
    }
}

/// `glossy_samples` up to its documented limit (256) renders at any `--packet`: the queues grow with the branching
/// instead of the render being refused for a queue capacity the user never set; the image does not change with it.
#[test]
fn the_largest_glossy_branching_renders_at_every_packet_size() {
    let dir = temp_dir("the_largest_glossy_branching_renders_at_every_packet_size");
    let scene = common::write(
        &dir,
        "glossy.toml",
        "[camera]\neye = [0, 1, 4]\nlook_at = [0, 0.5, 0]\n[image]\nwidth = 12\nheight = 8\nspp = 1\n[render]\n\
         glossy_samples = 256\nmax_depth = 1\n[[light]]\nposition = [0, 3, 2]\nintensity = 10\n[materials.g]\n\
         type = \"glossy\"\nkd = 0.2\nks = 0.6\nns = 64\n[[sphere]]\ncenter = [0, 0.5, 0]\nradius = 0.5\n\
         subdivisions = 1\nmaterial = \"g\"\n[[quad]]\norigin = [-5, 0, 5]\nu = [10, 0, 0]\nv = [0, 0, -10]\n",
    );
    let mut images = Vec::new();
    for packet in ["8x8", "16x16", "1x1"] {
        let image = dir.join(format!("{packet}.exr"));
        let out =
            raystream(&["render", scene.to_str().unwrap(), "-o", image.to_str().unwrap(), "-q", "--packet", packet]);
        assert!(out.status.success(), "--packet {packet}: {}", String::from_utf8_lossy(&out.stderr));
        images.push(std::fs::read(&image).unwrap());
    }
    assert!(images.windows(2).all(|w| w[0] == w[1]), "the queue capacity changed the image");
}

/// `accuracy` and `bench` size their queues from the plan as `render` does: a scene with the most glossy children
/// runs in both instead of stopping at the queue-capacity check.
#[test]
fn accuracy_and_bench_take_the_largest_glossy_branching() {
    let dir = temp_dir("accuracy_and_bench_take_the_largest_glossy_branching");
    let scenes = dir.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    let scene = common::write(
        &scenes,
        "glossy.toml",
        "[camera]\neye = [0, 1, 4]\nlook_at = [0, 0.5, 0]\n[image]\nwidth = 12\nheight = 8\nspp = 1\n[render]\n\
         glossy_samples = 256\nmax_depth = 1\n[[light]]\nposition = [0, 3, 2]\nintensity = 10\n[materials.g]\n\
         type = \"glossy\"\nkd = 0.2\nks = 0.6\nns = 64\n[[sphere]]\ncenter = [0, 0.5, 0]\nradius = 0.5\n\
         subdivisions = 1\nmaterial = \"g\"\n[[quad]]\norigin = [-5, 0, 5]\nu = [10, 0, 0]\nv = [0, 0, -10]\n",
    );
    let acc = dir.join("acc");
    let out = raystream(&["accuracy", scene.to_str().unwrap(), "--quick", "--out", acc.to_str().unwrap()]);
    assert!(out.status.success(), "accuracy: {}", String::from_utf8_lossy(&out.stderr));
    assert!(acc.join("accuracy.csv").is_file());
    let bench = dir.join("bench");
    let out = raystream(&["bench", "--quick", "--scenes", scenes.to_str().unwrap(), "--out", bench.to_str().unwrap()]);
    assert!(out.status.success(), "bench: {}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(bench.join("report.md")).unwrap().contains("glossy"));
}

/// `bench --camera-path` and `bench --shutter-sweep` on the shipped motion scenes, as smoke runs: the reports are
/// written with a row per frame or per shutter and policy; a scene without moving geometry is refused on one line
/// with nothing written.
#[test]
fn bench_takes_a_camera_path_and_sweeps_the_shutter() {
    let dir = temp_dir("bench-motion");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let path_out = dir.join("path");
    let fly = root.join("motion/flythrough.toml");
    let out = raystream(&[
        "bench",
        "--quick",
        "--camera-path",
        fly.to_str().unwrap(),
        "--path-frames",
        "2",
        "--out",
        path_out.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(path_out.join("camera-path.md")).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(path_out.join("camera-path.json")).unwrap()).unwrap();
    let frames: Vec<u64> = json.as_array().unwrap().iter().map(|f| f["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames, [1, 48], "{md}");
    assert!(md.contains("| mean of frames |"), "{md}");
    let sweep_out = dir.join("sweep");
    let hall = root.join("motion/poolhall.toml");
    let out = raystream(&[
        "bench",
        "--quick",
        "--shutter-sweep",
        hall.to_str().unwrap(),
        "--out",
        sweep_out.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sweep_out.join("shutter-sweep.json")).unwrap()).unwrap();
    let points = json.as_array().unwrap();
    assert_eq!(points.len(), 12);
    // Closed, nothing moves; open, the three balls do, at every shutter length.
    assert!(points.iter().all(|p| (p["shutter"].as_f64() == Some(0.0)) == (p["moving_triangles"].as_u64() == Some(0))));
    assert!(sweep_out.join("fig7_shutter.svg").exists());
    let still = root.join("whitted.toml");
    let refused = dir.join("refused");
    let out = raystream(&["bench", "--shutter-sweep", still.to_str().unwrap(), "--out", refused.to_str().unwrap()]);
    assert_clean_failure(&out, "has no moving geometry", &refused.join("shutter-sweep.md"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `render --frames` with `--part`, `--crop` or `--samples` writes each frame's part, and `merge --frames` joins
/// each frame's parts into the file `render --frames` writes whole, byte for byte; parts of different frames
/// refuse to merge, and a part is an .exr.
#[test]
fn frames_render_in_parts_that_merge_per_frame() {
    let dir = temp_dir("frames-parts");
    let p = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let small = ["--width", "16", "--height", "12", "--spp", "4", "-q", "--frames", "3..5"];
    let render = |extra: &[&str]| raystream(&[&["render"][..], &small[..], extra].concat());
    for (o, extra) in [
        ("whole.exr", vec![]),
        ("a.exr", vec!["--part", "1/2"]),
        ("b.exr", vec!["--part", "2/2"]),
        ("left.####.exr", vec!["--crop", "0,0,8,12"]),
        ("right.####.exr", vec!["--crop", "8,0,16,12", "--samples", "0..1", "--samples", "1..4"]),
    ] {
        let out = render(&[&["-o", &p(o)][..], &extra[..]].concat());
        assert!(out.status.success(), "{o}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let merge = |extra: &[&str]| raystream(&[&["merge", "-q"][..], extra].concat());
    let out = merge(&["--frames", "3..5", &p("a.exr"), &p("b.exr"), "-o", &p("parts.exr")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = merge(&["--frames", "3..=4", &p("left.####.exr"), &p("right.####.exr"), "-o", &p("crops.#.exr")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for (f, crops) in [(3, "crops.3.exr"), (4, "crops.4.exr")] {
        let whole = std::fs::read(dir.join(format!("whole.000{f}.exr"))).unwrap();
        assert!(std::fs::read(dir.join(format!("parts.000{f}.exr"))).unwrap() == whole, "frame {f} by --part");
        assert!(std::fs::read(dir.join(crops)).unwrap() == whole, "frame {f} by --crop and --samples");
    }
    assert!(std::fs::read(dir.join("whole.0003.exr")).unwrap() != std::fs::read(dir.join("whole.0004.exr")).unwrap());
    // Halves of two different frames: the frame is part of the scene's hash.
    let mixed = dir.join("mixed.exr");
    let out = merge(&[&p("a.0003.exr"), &p("b.0004.exr"), "-o", mixed.to_str().unwrap()]);
    assert_clean_failure(&out, "rendered from a different scene", &mixed);
    // A missing part of the last frame fails before the first frame is merged.
    std::fs::remove_file(dir.join("b.0004.exr")).unwrap();
    let out = merge(&["--frames", "3..5", &p("a.exr"), &p("b.exr"), "-o", &p("again.exr")]);
    assert_fails_before_work(&out, FAILURE, "b.0004.exr", &[&dir.join("again.0003.exr"), &dir.join("again.0004.exr")]);
    let out = render(&["-o", &p("part.png"), "--part", "1/2"]);
    assert_fails_before_work(&out, FAILURE, "a part (--crop, --samples, --part) is written as .exr", &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every frame's output is checked before the first frame renders: a later frame's name that is a folder fails
/// at once and writes no frame, as does a `#` in a folder's name (only the file name is numbered) and a folder that
/// does not exist.
#[test]
fn every_frame_output_is_checked_before_the_first_frame_renders() {
    let dir = temp_dir("frames-outputs");
    std::fs::create_dir_all(dir.join("f.0001.png")).unwrap();
    let small = ["render", "--width", "8", "--height", "6", "--frames", "0..2"];
    let out = raystream(&[&small[..], &["-o", dir.join("f.png").to_str().unwrap()]].concat());
    let first = dir.join("f.0000.png");
    assert_fails_before_work(&out, FAILURE, "f.0001.png: is a folder; give a file name", &[&first]);
    std::fs::create_dir_all(dir.join("shot0")).unwrap();
    let pattern = dir.join("shot#").join("f.png");
    let out = raystream(&[&small[..], &["-o", pattern.to_str().unwrap()]].concat());
    let needle = format!("the folder {} does not exist", dir.join("shot#").display());
    assert_fails_before_work(&out, FAILURE, &needle, &[&dir.join("shot0").join("f.0000.png")]);
    let nowhere = dir.join("no").join("out.exr");
    let out = raystream(&[&small[..], &["-o", nowhere.to_str().unwrap(), "--samples", "0..1"]].concat());
    assert_fails_before_work(&out, FAILURE, "does not exist", &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A deforming animation (a mesh sequence, a keyed box and a camera path) renders as a numbered sequence whose
/// BVH is built for the first frame and refit (or rebuilt, past the SAH threshold) for the others, with one line
/// per frame and one statistics record per frame.
#[test]
fn a_deforming_animation_renders_as_a_sequence_with_refit_and_per_frame_statistics() {
    let dir = temp_dir("frames-wave");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/motion/wave.toml");
    let (o, stats) = (dir.join("wave.png"), dir.join("stats.json"));
    let out = raystream(&[
        "render",
        scene,
        "--width",
        "24",
        "--height",
        "16",
        "--frames",
        "1..=3",
        "-o",
        o.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in 1..=3 {
        assert!(dir.join(format!("wave.000{f}.png")).exists(), "frame {f}");
        assert_eq!(stdout.lines().filter(|l| l.starts_with(&format!("frame {f:>5}"))).count(), 1, "{stdout}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let frames = json["frames"].as_array().unwrap();
    let numbers: Vec<u64> = frames.iter().map(|f| f["frame"].as_u64().unwrap()).collect();
    assert_eq!(numbers, [1, 2, 3]);
    let updates: Vec<&str> = frames.iter().map(|f| f["bvh_update"].as_str().unwrap()).collect();
    assert_eq!(updates[0], "build", "{updates:?}");
    assert!(updates[1..].iter().all(|u| u.starts_with("refit (SAH ratio") || u.starts_with("rebuild")), "{updates:?}");
    assert!(frames[1..].iter().all(|f| f["sah_cost"].as_f64().is_some_and(|c| c > 0.0)), "{json}");
    // The whole sequence's rays are the sum of its frames'.
    let rays = |s: &serde_json::Value| {
        s["records"].as_array().unwrap().iter().map(|r| r["rays"].as_u64().unwrap()).sum::<u64>()
    };
    assert_eq!(rays(&json["stats"]), frames.iter().map(|f| rays(&f["stats"])).sum::<u64>());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `bench --render-vs-trace` on the embedded scene, as a smoke run (no timing is asserted): both modes, the kernel
/// that ran named, the replay's rays and hits equal to the render's (the mode refuses to report otherwise), both
/// speeds, the share kept and the targets in the report.
#[test]
fn bench_render_vs_trace_reports_both_sides_on_the_same_rays() {
    let dir = temp_dir("render-vs-trace");
    let out_dir = dir.join("report");
    let out =
        raystream(&["bench", "--render-vs-trace", "--quick", "--isa", "scalar", "--out", out_dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("render-vs-trace.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    let modes: Vec<&str> = rows.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["RCS", "WRT"]);
    // The rays and hits of the same renders made here through the library: RCS is the Whitted version at depth 0.
    for (row, depth) in rows.iter().zip([Some(0), None]) {
        let mut scene = raystream::bench::whitted_version(&raystream::scene::default_scene());
        scene.image.height = (32.0 * scene.image.height as f64 / scene.image.width as f64).round() as u32;
        scene.image.width = 32;
        scene.tree.max_depth = depth.unwrap_or(scene.tree.max_depth);
        let renderer = raystream::render::Renderer::new(&scene).unwrap();
        let stats = renderer.render(&raystream::policy::Policy::RayType, &Default::default()).unwrap().stats;
        let hits: u64 = stats.by_type().iter().map(|b| b.hits).sum();
        assert_eq!(row["rays"].as_u64(), Some(stats.total_rays()), "{row}");
        assert_eq!(row["hits"].as_u64(), Some(hits), "{row}");
    }
    for r in rows {
        assert_eq!(r["kernel"], "hybrid/scalar", "{r}");
        assert_eq!(r["kept_target"], 0.6);
        for key in ["render_seconds", "trace_seconds", "render_mrays", "trace_mrays", "kept"] {
            assert!(r[key].as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{key}: {r}");
        }
    }
    assert_eq!(rows[0]["render_target_mrays"], 10.0);
    assert_eq!(rows[1]["render_target_mrays"], 5.0);
    let md = std::fs::read_to_string(out_dir.join("render-vs-trace.md")).unwrap();
    assert!(md.contains("| RCS | hybrid/scalar |") && md.contains("| WRT | hybrid/scalar |"), "{md}");
    // A missing scene is a one-line error, and no report is written.
    let missing = dir.join("nope.toml");
    let refused = dir.join("refused");
    let out = raystream(&["bench", "--render-vs-trace", missing.to_str().unwrap(), "--out", refused.to_str().unwrap()]);
    assert_clean_failure(&out, "nope.toml", &refused.join("render-vs-trace.md"));
}
