//! Split renders merge to the single-machine image bit for bit, whatever the split; parts do not depend on policy,
//! packet size, tile size or threads; `raystream merge` refuses parts that do not belong together, overlap or
//! leave a gap, with one line naming the part.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::Scene;
use raystream::split::merge::plan;
use raystream::split::part::{read_header, read_part, write_part, PartHeader};
use raystream::split::{split, uncovered, Chunk, FilmSums, Region, SampleRange, SplitKind};

/// The mixed scene at an awkward size (no side a multiple of the tile or packet) and 5 jittered spp.
fn scene() -> Scene {
    let mut s = common::mixed_scene(37, 29);
    s.image.spp = 5;
    s
}

fn options(threads: usize) -> RenderOptions {
    RenderOptions { threads, ..RenderOptions::default() }
}

fn bits(rgb: &[f32]) -> Vec<u32> {
    rgb.iter().map(|v| v.to_bits()).collect()
}

/// Renders every group of chunks on its own (as separate farm tasks would), merges the films in reverse order of
/// rendering, and checks the result against the whole render bit for bit.
fn assert_split_is_exact(renderer: &Renderer, scene: &Scene, groups: &[Vec<Chunk>], what: &str) {
    let whole = renderer.render(&Policy::RayType, &options(2)).unwrap().image;
    let (w, h) = (scene.image.width, scene.image.height);
    let all: Vec<Chunk> = groups.iter().flatten().copied().collect();
    assert!(uncovered(Chunk::full(w, h, scene.image.spp), &all).is_empty(), "{what}: the split covers the render");
    assert_eq!(all.iter().map(Chunk::volume).sum::<u64>(), Chunk::full(w, h, scene.image.spp).volume(), "{what}");
    let mut merged = FilmSums::new(w, h, Region::full(w, h));
    for group in groups.iter().rev() {
        let part = renderer.render_chunks(&Policy::RayType, &options(2), group).unwrap();
        merged.add(&part.sums).unwrap();
    }
    assert!(merged.counts().iter().all(|&n| n == scene.image.spp), "{what}: every pixel has every sample");
    assert_eq!(bits(&merged.resolve().rgb), bits(&whole.rgb), "{what}: merged differs from the whole render");
}

fn chunk(x0: u32, y0: u32, x1: u32, y1: u32, s0: u32, s1: u32) -> Chunk {
    Chunk { region: Region::new(x0, y0, x1, y1).unwrap(), samples: SampleRange::new(s0, s1).unwrap() }
}

#[test]
fn tiles_sample_ranges_and_mixed_splits_merge_to_the_whole_render() {
    let scene = scene();
    let renderer = Renderer::new(&scene).unwrap();
    let (w, h, spp) = (37, 29, 5);
    for n in [1, 2, 3, 7, 8] {
        let parts = split(SplitKind::Tiles, n, w, h, spp).unwrap();
        assert_split_is_exact(&renderer, &scene, &parts.iter().map(|c| vec![*c]).collect::<Vec<_>>(), "tiles");
    }
    for n in [1, 2, 3, 5] {
        let parts = split(SplitKind::Samples, n, w, h, spp).unwrap();
        assert_split_is_exact(&renderer, &scene, &parts.iter().map(|c| vec![*c]).collect::<Vec<_>>(), "samples");
    }
    // Uneven sample ranges, one of a single sample.
    let uneven = vec![vec![chunk(0, 0, w, h, 0, 1)], vec![chunk(0, 0, w, h, 1, 4)], vec![chunk(0, 0, w, h, 4, 5)]];
    assert_split_is_exact(&renderer, &scene, &uneven, "uneven sample ranges");
    // Mixed: a strip with every sample; the rest cut into rectangles of their own sample ranges; a one-pixel
    // chunk; and tasks that hold several chunks each.
    let mixed = vec![
        vec![chunk(0, 0, 13, 29, 0, 5)],
        vec![chunk(13, 0, 37, 10, 0, 2), chunk(13, 10, 36, 29, 3, 5)],
        vec![chunk(13, 0, 37, 10, 2, 5)],
        vec![chunk(13, 10, 36, 29, 0, 3), chunk(36, 10, 37, 11, 0, 5)],
        vec![chunk(36, 11, 37, 29, 0, 5)],
    ];
    assert_split_is_exact(&renderer, &scene, &mixed, "mixed");
}

/// A random split: the whole render cut again and again along a random axis (x, y or samples) at a random place.
fn random_split(seed: u64, whole: Chunk, pieces: usize) -> Vec<Chunk> {
    let mut state = seed;
    let mut next = |n: u32| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) % u64::from(n)) as u32
    };
    let mut chunks = vec![whole];
    while chunks.len() < pieces {
        let i = next(chunks.len() as u32) as usize;
        let c = chunks[i];
        let axis = next(3);
        let (lo, hi) = match axis {
            0 => (c.region.x0, c.region.x1),
            1 => (c.region.y0, c.region.y1),
            _ => (c.samples.start, c.samples.end),
        };
        if hi - lo < 2 {
            continue;
        }
        let at = lo + 1 + next(hi - lo - 1);
        let (mut a, mut b) = (c, c);
        match axis {
            0 => (a.region.x1, b.region.x0) = (at, at),
            1 => (a.region.y1, b.region.y0) = (at, at),
            _ => (a.samples.end, b.samples.start) = (at, at),
        }
        chunks[i] = a;
        chunks.push(b);
    }
    chunks
}

#[test]
fn random_splits_merge_to_the_whole_render() {
    let scene = scene();
    let renderer = Renderer::new(&scene).unwrap();
    let whole = Chunk::full(37, 29, 5);
    for seed in 1..=6 {
        let chunks = random_split(seed, whole, 3 + 4 * seed as usize);
        // Tasks of one, two or three chunks.
        let groups: Vec<Vec<Chunk>> = chunks.chunks(1 + seed as usize % 3).map(<[Chunk]>::to_vec).collect();
        assert_split_is_exact(&renderer, &scene, &groups, &format!("random split {seed}"));
    }
}

#[test]
fn one_sample_per_pixel_splits_are_exact_too() {
    // At 1 spp the camera ray goes through the pixel centre: a part must not jitter because it holds few samples.
    let mut scene = scene();
    scene.image.spp = 1;
    let renderer = Renderer::new(&scene).unwrap();
    let parts = split(SplitKind::Tiles, 6, 37, 29, 1).unwrap();
    assert_split_is_exact(&renderer, &scene, &parts.iter().map(|c| vec![*c]).collect::<Vec<_>>(), "1 spp tiles");
}

#[test]
fn parts_do_not_depend_on_policy_packet_tile_size_or_threads() {
    let scene = scene();
    let renderer = Renderer::new(&scene).unwrap();
    let chunks = [chunk(3, 2, 30, 27, 1, 4), chunk(30, 2, 37, 27, 0, 2)];
    let reference = renderer.render_chunks(&Policy::RayType, &options(1), &chunks).unwrap().sums;
    let dir = common::temp_dir("split", "independent");
    let header = PartHeader::new(&scene, &options(1), chunks.to_vec());
    write_part(&dir.join("reference.exr"), &header, &reference).unwrap();
    let reference_bytes = std::fs::read(dir.join("reference.exr")).unwrap();
    for (policy, packet, tile, threads) in [
        (Policy::Runs, (4, 4), 32, 2),
        (Policy::Single, (1, 1), 8, 2),
        (Policy::RayType, (16, 16), 16, 1),
        (Policy::RayType, (3, 5), 32, 2),
    ] {
        let opts = RenderOptions {
            packet: PacketShape::new(packet.0, packet.1).unwrap(),
            tile_size: tile,
            threads,
            ..RenderOptions::default()
        };
        let sums = renderer.render_chunks(&policy, &opts, &chunks).unwrap().sums;
        assert_eq!(sums, reference, "{policy:?} {packet:?} tile {tile} threads {threads}");
        // The header records no option that does not change the image, so the files are identical too.
        let path = dir.join("other.exr");
        write_part(&path, &PartHeader::new(&scene, &opts, chunks.to_vec()), &sums).unwrap();
        assert_eq!(
            std::fs::read(&path).unwrap(),
            reference_bytes,
            "{policy:?} {packet:?} tile {tile} threads {threads}"
        );
    }
}

#[test]
fn part_files_round_trip_the_sums_exactly() {
    let scene = scene();
    let renderer = Renderer::new(&scene).unwrap();
    let chunks = vec![chunk(5, 3, 20, 11, 0, 2), chunk(8, 15, 31, 29, 2, 5)];
    let mut sums = renderer.render_chunks(&Policy::RayType, &options(2), &chunks).unwrap().sums;
    let dir = common::temp_dir("split", "round-trip");
    let path = dir.join("part.exr");
    let header = PartHeader::new(&scene, &options(2), chunks.clone());
    write_part(&path, &header, &sums).unwrap();
    let part = read_part(&path).unwrap();
    assert_eq!(part.header, header);
    assert_eq!(part.sums, sums);
    assert_eq!(part.sums.window(), Region::new(5, 3, 31, 29).unwrap());
    assert_eq!(part.sums.pixel(5, 3).1, 2);
    assert_eq!(part.sums.pixel(30, 28).1, 3);
    assert_eq!(part.sums.pixel(25, 5).1, 0, "inside the window, in no chunk");
    // Values that need the high words, and a saturated channel.
    let big = [u64::MAX, (7 << 32) + 5, 1 << 40];
    let mut huge = FilmSums::new(37, 29, Region::new(5, 3, 31, 29).unwrap());
    huge.add_tile(raystream::film::Tile { x0: 5, y0: 3, width: 1, height: 1 }, &[big], 0);
    let before = sums.pixel(5, 3).0;
    sums.add(&huge).unwrap();
    write_part(&path, &header, &sums).unwrap();
    let expected = [u64::MAX, before[1] + big[1], before[2] + big[2]];
    assert_eq!(read_part(&path).unwrap().sums.pixel(5, 3), (expected, 2));
}

#[test]
fn a_split_through_part_files_and_merge_is_the_whole_render() {
    let scene = scene();
    let renderer = Renderer::new(&scene).unwrap();
    let whole = renderer.render(&Policy::RayType, &options(2)).unwrap().image;
    let dir = common::temp_dir("split", "files");
    let mut paths = Vec::new();
    for (i, c) in random_split(11, Chunk::full(37, 29, 5), 9).into_iter().enumerate() {
        let sums = renderer.render_chunks(&Policy::Runs, &options(1), &[c]).unwrap().sums;
        let path = dir.join(format!("part-{i}.exr"));
        write_part(&path, &PartHeader::new(&scene, &options(1), vec![c]), &sums).unwrap();
        paths.push(path);
    }
    let plan = plan(&paths).unwrap();
    assert!(plan.missing().is_empty());
    let merged = plan.merge().unwrap();
    assert_eq!(bits(&merged.sums.resolve().rgb), bits(&whole.rgb));
    let out = dir.join("merged.exr");
    merged.write(&out).unwrap();
    let single = dir.join("single.exr");
    raystream::output::write_image(&single, whole.width, whole.height, &whole.rgb).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&single).unwrap(), "the very file render -o writes");
}

// ---- the command line: render writes parts, merge refuses what does not belong ----

fn raystream(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_raystream")).args(args).output().expect("the binary runs")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Runs `raystream ARGS`, which must succeed.
fn ok(args: &[&str]) -> String {
    let out = raystream(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "raystream {args:?} failed: {stderr}");
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `raystream ARGS`, which must fail with exit status 1 and exactly the one line `error: MESSAGE`.
fn refused(args: &[&str], message: &str) {
    let out = raystream(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "raystream {args:?}: {stderr}");
    assert_eq!(stderr, format!("error: {message}\n"), "raystream {args:?}");
}

const SMALL: [&str; 6] = ["--width", "24", "--height", "18", "--spp", "4"];

/// Renders the default scene at 24x18, 4 spp with `extra` arguments into `dir/name`.
fn render_part(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    render_at(dir, name, (24, 18, 4), extra)
}

/// Renders the default scene at `width` x `height`, `spp` with `extra` arguments into `dir/name`.
fn render_at(dir: &Path, name: &str, (width, height, spp): (u32, u32, u32), extra: &[&str]) -> PathBuf {
    let path = dir.join(name);
    let size = [width.to_string(), height.to_string(), spp.to_string()];
    let mut args = vec!["render", "-q", "-o", p(&path), "--width", &size[0], "--height", &size[1], "--spp", &size[2]];
    args.extend(extra);
    ok(&args);
    path
}

#[test]
fn render_parts_by_crop_samples_and_part_merge_to_the_file_render_writes() {
    let dir = common::temp_dir("split", "cli");
    let single = render_part(&dir, "single.exr", &[]);
    let single_png = render_part(&dir, "single.png", &[]);
    let a = render_part(&dir, "a.exr", &["--crop", "0,0,24,7", "--samples", "0..1", "--samples", "1..4"]);
    let b = render_part(&dir, "b.exr", &["--crop", "0,7,10,18", "--threads", "1", "--policy", "single"]);
    let c = render_part(&dir, "c.exr", &["--crop", "10,7,24,18", "--samples", "2..4", "--packet", "4x4"]);
    let d = render_part(&dir, "d.exr", &["--crop", "10,7,24,18", "--samples", "0..2"]);
    let merged = dir.join("merged.exr");
    let stdout = ok(&["merge", p(&d), p(&b), p(&a), p(&c), "-o", p(&merged)]);
    assert!(stdout.contains("4 parts, 5 chunks of a 24x18 render at 4 spp"), "{stdout}");
    assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(&single).unwrap());
    let merged_png = dir.join("merged.png");
    ok(&["merge", p(&a), p(&b), p(&c), p(&d), "-o", p(&merged_png), "-q"]);
    assert_eq!(std::fs::read(&merged_png).unwrap(), std::fs::read(&single_png).unwrap());
    // --part: by samples, by tiles, and several parts in one run (one scene load, one BVH).
    for split in ["samples", "tiles"] {
        let parts: Vec<PathBuf> = ["1/3", "2-3/3"]
            .iter()
            .map(|spec| render_part(&dir, &format!("{split}-{}.exr", &spec[..1]), &["--part", spec, "--split", split]))
            .collect();
        let out = dir.join(format!("{split}.exr"));
        ok(&["merge", p(&parts[0]), p(&parts[1]), "-o", p(&out), "-q"]);
        assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&single).unwrap(), "--split {split}");
    }
    let header = read_header(&dir.join("tiles-2.exr")).unwrap();
    assert_eq!(header.chunks.len(), 2);
    assert_eq!((header.width, header.height, header.spp), (24, 18, 4));
}

#[test]
fn render_refuses_parts_that_do_not_fit_the_image() {
    let dir = common::temp_dir("split", "render-refusals");
    let out = dir.join("part.exr");
    let o = p(&out);
    let small = |extra: &[&'static str]| -> Vec<&str> { [&["render", "-o", o][..], &SMALL[..], extra].concat() };
    refused(&small(&["--crop", "0,0,25,18"]), "--crop 0,0,25,18 reaches outside the 24x18 image");
    refused(&small(&["--samples", "2..5"]), "--samples 2..5 reaches past the scene's 4 spp");
    refused(&small(&["--part", "1/5"]), "--part: 5 parts by samples need 1 to 4 parts: the render has 4 spp");
    refused(
        &small(&["--samples", "0..2", "--samples", "1..3"]),
        "the chunks overlap: pixels 0,0,24,18 samples 1..2 are in two of them",
    );
    let png = dir.join("part.png");
    refused(
        &["render", "-o", p(&png), "--samples", "0..1"],
        &format!("{}: a part (--crop, --samples, --part) is written as .exr, for `raystream merge`", p(&png)),
    );
    assert!(!out.exists() && !png.exists(), "no output after a refusal");
    // Malformed values are argument errors (exit 2), like every other option's.
    for bad in [["--crop", "1,2,3"], ["--samples", "3..3"], ["--part", "0/4"]] {
        let out = raystream(&[&["render", "-o", o], &bad[..]].concat());
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
    }
    let out = raystream(&["render", "-o", o, "--split", "tiles"]);
    assert_eq!(out.status.code(), Some(2), "--split without --part");
    let out = raystream(&["render", "-o", o, "--part", "1/2", "--crop", "0,0,2,2"]);
    assert_eq!(out.status.code(), Some(2), "--part with --crop");
}

#[test]
fn merge_refuses_parts_that_do_not_belong_together() {
    let dir = common::temp_dir("split", "merge-refusals");
    let out = dir.join("out.exr");
    let a = render_part(&dir, "a.exr", &["--samples", "0..2"]);
    let b = render_part(&dir, "b.exr", &["--samples", "2..4"]);
    let merge = |parts: &[&Path]| -> Vec<String> {
        let mut args: Vec<String> = vec!["merge".into()];
        args.extend(parts.iter().map(|p| p.to_str().unwrap().to_string()));
        args.extend(["-o".into(), out.to_str().unwrap().into()]);
        args
    };
    let check = |parts: &[&Path], message: &str| {
        let args = merge(parts);
        refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), message);
        assert!(!out.exists(), "no output after a refusal: {message}");
    };
    let (pa, pb) = (p(&a), p(&b));
    // Another scene: the glass-and-metal scene file at the same size.
    let scene_file = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/glass_and_metal.toml");
    let other_scene = render_part(&dir, "scene.exr", &[scene_file, "--samples", "2..4"]);
    let (ha, hs) = (read_header(&a).unwrap().scene, read_header(&other_scene).unwrap().scene);
    check(
        &[&a, &other_scene],
        &format!(
            "{}: does not belong with {pa}: rendered from a different scene: hash {hs}, not {ha}",
            p(&other_scene)
        ),
    );
    let size = render_at(&dir, "size.exr", (25, 18, 4), &["--samples", "2..4"]);
    check(&[&a, &size], &format!("{}: does not belong with {pa}: has image size 25x18, not 24x18", p(&size)));
    let spp = render_at(&dir, "spp.exr", (24, 18, 5), &["--samples", "2..4"]);
    check(&[&a, &spp], &format!("{}: does not belong with {pa}: has spp 5, not 4", p(&spp)));
    // Settings beyond the scene (here the ray-tree depth, from a scene file that differs only in it).
    let deep = std::fs::read_to_string(scene_file).unwrap();
    let shallow = common::write(&dir, "shallow.toml", &deep.replacen("max_depth = 50", "max_depth = 3", 1));
    let deep_part = render_part(&dir, "deep.exr", &[scene_file, "--samples", "0..2"]);
    let shallow_part = render_part(&dir, "shallow.exr", &[p(&shallow), "--samples", "2..4"]);
    let msg = read_header(&shallow_part).unwrap().mismatch(&read_header(&deep_part).unwrap()).unwrap();
    assert!(msg.starts_with("has settings max-depth 50"), "{msg}");
    check(
        &[&shallow_part, &deep_part],
        &format!("{}: does not belong with {}: {msg}", p(&deep_part), p(&shallow_part)),
    );
    // Another version or sampler: headers written by hand, as another build would write them.
    let part = read_part(&b).unwrap();
    for (name, edit, what) in [
        (
            "version.exr",
            PartHeader { version: "0.0.9".into(), ..part.header.clone() },
            "made by raystream 0.0.9, not 0.1.0".to_string(),
        ),
        (
            "sampler.exr",
            PartHeader { sampler: "sobol-1".into(), ..part.header.clone() },
            format!("sampled by sobol-1, not {}", raystream::rng::SAMPLER),
        ),
    ] {
        let path = dir.join(name);
        write_part(&path, &edit, &part.sums).unwrap();
        check(&[&a, &path], &format!("{}: does not belong with {pa}: {what}", p(&path)));
    }
    // Overlaps: across parts, and within one.
    let c = render_part(&dir, "c.exr", &["--crop", "5,5,9,9", "--samples", "1..3"]);
    check(&[&a, &b, &c], &format!("{}: overlaps {pa}: pixels 5,5,9,9 samples 1..2 are in both", p(&c)));
    let twice = dir.join("twice.exr");
    let header = PartHeader { chunks: vec![chunk(0, 0, 24, 18, 0, 2), chunk(0, 0, 4, 4, 1, 3)], ..part.header.clone() };
    write_part(&twice, &header, &FilmSums::new(24, 18, Region::full(24, 18))).unwrap();
    check(&[&twice], &format!("{}: its chunks overlap: pixels 0,0,4,4 samples 1..2 are in two of them", p(&twice)));
    // The same file twice, however it is spelt, and an output that is a part.
    let spelt = dir.join(".").join("a.exr");
    check(&[&a, &spelt], &format!("{}: given twice (also as {pa})", p(&spelt)));
    refused(&["merge", pa, pb, "-o", pa], &format!("{pa}: -o and a part name the same file"));
    // Not a part: an image render writes, a file that is no EXR, a file that is not there.
    let image = render_part(&dir, "image.exr", &[]);
    let not_a_part = "is not a raystream part (no raystreamPart attribute); parts come from `raystream render \
                      --crop/--samples/--part`";
    check(&[&a, &image], &format!("{}: {not_a_part}", p(&image)));
    let text = common::write(&dir, "text.exr", "not an image\n");
    let err = raystream(&merge(&[&a, &text]).iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&err.stderr);
    assert!(
        stderr.starts_with(&format!("error: {}: is not a readable OpenEXR file", p(&text)))
            && stderr.lines().count() == 1,
        "{stderr}"
    );
    let absent = dir.join("absent.exr");
    let err = raystream(&merge(&[&a, &absent]).iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&err.stderr);
    assert!(stderr.starts_with(&format!("error: {}: ", p(&absent))) && err.status.code() == Some(1), "{stderr}");
    // A damaged part: its counts disagree with its chunk list.
    let damaged = dir.join("damaged.exr");
    let mut wrong = FilmSums::new(24, 18, Region::full(24, 18));
    wrong.add_tile(raystream::film::Tile { x0: 0, y0: 0, width: 24, height: 18 }, &vec![[0; 3]; 24 * 18], 3);
    write_part(&damaged, &PartHeader { chunks: vec![chunk(0, 0, 24, 18, 2, 4)], ..part.header.clone() }, &wrong)
        .unwrap();
    check(
        &[&a, &damaged],
        &format!("{}: pixel 0,0 has 3 samples where its chunks give 2: the file is damaged", p(&damaged)),
    );
    // And the two that belong together merge.
    ok(&["merge", pa, pb, "-o", p(&out), "-q"]);
}

#[test]
fn merge_refuses_a_gap_unless_partial_and_then_says_what_is_missing() {
    let dir = common::temp_dir("split", "gaps");
    let out = dir.join("out.exr");
    let a = render_part(&dir, "a.exr", &["--part", "1/4", "--split", "tiles"]);
    let c = render_part(&dir, "c.exr", &["--part", "3-4/4", "--split", "tiles"]);
    let gap = "the parts leave a gap: 432 of 1728 pixel samples are in no part (pixels 12,0,24,9 samples 0..4)";
    refused(&["merge", p(&a), p(&c), "-o", p(&out)], &format!("{gap}; give --partial to merge them anyway"));
    let png = dir.join("out.png");
    refused(
        &["merge", p(&a), p(&c), "-o", p(&png), "--partial"],
        &format!("{}: {gap}; a partial merge must be written as .exr, whose header says so", p(&png)),
    );
    assert!(!out.exists() && !png.exists());
    let result = raystream(&["merge", p(&a), p(&c), "-o", p(&out), "--partial"]);
    assert!(result.status.success());
    assert_eq!(String::from_utf8_lossy(&result.stderr), format!("warning: {gap}; writing a partial image\n"));
    // The header says it is partial and what is missing; the missing pixels are black, the others exact.
    let meta = exr::meta::MetaData::read_from_file(&out, false).unwrap();
    let attrs = &meta.headers[0].own_attributes;
    let comments = attrs.comments.as_ref().unwrap().to_string();
    assert!(
        comments.starts_with("partial render: 432 of 1728 pixel samples are missing (pixels 12,0,24,9 samples 0..4)"),
        "{comments}"
    );
    let missing = attrs.other.get(&exr::meta::attribute::Text::from("raystreamMissing")).unwrap();
    match missing {
        exr::meta::attribute::AttributeValue::Text(text) => assert_eq!(text.to_string(), "chunk 12,0,24,9 0..4\n"),
        other => panic!("raystreamMissing is {other:?}"),
    }
    let single = render_part(&dir, "single.exr", &[]);
    let read = |path: &Path| {
        let image = exr::prelude::read_first_rgba_layer_from_file(
            path,
            |size, _| vec![[0f32; 3]; size.width() * size.height()],
            |px: &mut Vec<[f32; 3]>, pos, (r, g, b, _a): (f32, f32, f32, f32)| px[pos.y() * 24 + pos.x()] = [r, g, b],
        )
        .unwrap();
        image.layer_data.channel_data.pixels
    };
    let (partial, whole) = (read(&out), read(&single));
    for y in 0..18 {
        for x in 0..24 {
            let expect = if (12..24).contains(&x) && y < 9 { [0.0; 3] } else { whole[y * 24 + x] };
            assert_eq!(partial[y * 24 + x].map(f32::to_bits), expect.map(f32::to_bits), "pixel {x},{y}");
        }
    }
}

/// OpenEXR's own `exrheader` reads part files and partial merges, and shows what they are.
/// Built with the `tools` feature only (`.ci/run` installs OpenEXR's tools and turns it on).
#[cfg(feature = "tools")]
#[test]
fn openexr_reads_part_files() {
    let exrheader = common::required_tool("exrheader", "OpenEXR's tools: apt-get install openexr");
    let dir = common::temp_dir("split", "exrheader");
    let a = render_part(&dir, "a.exr", &["--crop", "2,3,20,15", "--samples", "1..3"]);
    let out = Command::new(&exrheader).arg(&a).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    for expected in [
        "dataWindow (type box2i): (2 3) - (19 14)",
        "displayWindow (type box2i): (0 0) - (23 17)",
        "count, 32-bit unsigned integer",
        "sum.R.hi, 32-bit unsigned integer",
        "sum.R.lo, 32-bit unsigned integer",
        "R, 16-bit floating-point",
        "raystreamPart (type string): \"format raystream-part 1",
        "chunk 2,3,20,15 1..3",
        "spp 4",
    ] {
        assert!(text.contains(expected), "exrheader does not show {expected:?}:\n{text}");
    }
}
