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
fn zero_and_absurd_image_sizes_are_clean_errors() {
    let dir = temp_dir("sizes");
    let output = dir.join("out.png");
    for (w, h) in [("0", "10"), ("10", "0"), ("100000", "100000")] {
        let out = raystream(&["render", "-o", output.to_str().unwrap(), "--width", w, "--height", h]);
        assert_clean_failure(&out, "image size", &output);
    }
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
