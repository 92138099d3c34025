//! The distribution scenes against high-spp references, pixel by pixel, as Mitsuba 3 tests its renders (issue 9
//! §6; ../shared/docs/drt-notes.md §5), with the machinery of `tests/common/stats.rs`.
//!
//! **The references** (`tests/data/refs/`): each scene at `stats::REF_WIDTH` pixels wide (the pool hall
//! at `stats::POOLHALL_WIDTH`), rendered as `REF_BATCHES` batches of `SPP_PER_BATCH` samples (samples `k * SPP_PER_BATCH ..` of
//! one long render, so 2,048 spp in all); per pixel and channel the batches' mean and variance, as EXRs, and a JSON
//! file saying how they were made. They take minutes (a release build on the loaded 2-vCPU machine: conference-drt
//! 135 s, rtrt 41 s, poolhall 68 s), so they are made by a command and committed (40 KB per scene, 165 KB for the
//! pool hall); `RAYSTREAM_REFS=poolhall,rtrt` before it remakes only those:
//!
//! ```sh
//! cargo test --release --test drt_statistical -- --ignored make_references
//! ```
//!
//! **What it catches, and what it does not.** Each scene's negative control fails by hundreds of pixels or the
//! whole-image mean; an area-light sampler that is not uniform fails all three scenes (hundreds of pixels each). A
//! lens sampler that bunches points towards the lens centre (circle of confusion 0.82 times the right one) and a
//! Phong lobe drawn one exponent too sharp pass here: those are caught by the analytic tests of
//! `tests/drt_convergence.rs`, which are the ones to trust for a single effect.
//!
//! **The test** renders `TEST_BATCHES` further batches (samples the reference never used) and compares their mean
//! with the reference's, per pixel and channel, by Student's t with the reference's variance
//! (`Comparison::ReferenceVariance`), and the whole image's mean per channel. Every test runs at the Šidák level
//! that gives each image a false-alarm rate of `FAMILY_ALPHA` = 1% for normal batch means, and, as Mitsuba 3 does,
//! an image passes when at most 0.25% of its pixels fail (`MITSUBA_FAILED_FRACTION`: 4 of the 1,728 here). The
//! tolerance is for heavy tails: a pixel where one sample in thousands finds a bright path (a caustic through
//! glass onto a glossy surface) has batch means far from normal, and such pixels failed 2 or 3 per image in trial
//! runs of a correct renderer; with the tolerance the stated 1% bounds the false-alarm rate. Systematic errors
//! fail many pixels or the whole-image mean. When an image fails, the message names a folder with the image, the
//! reference, its variance, the failed-pixel mask and the p-values.
//!
//! **Other samplers** than the references' (Sobol') are compared by Welch's test with `OTHER_SAMPLER_BATCHES`
//! batches and their own batch variance: the reference's variance is that of 16 Sobol' points, which another
//! sampler's batches need not have (independent samples, unbiased by construction, fail the reference-variance
//! test by 1294 of the pool hall's 6912 pixels).
//!
//! Each scene also has a **negative control**: a slightly wrong scene (a light 4% brighter, a lobe half as sharp, a
//! lens twice as wide) must fail, so passing means something.

#[path = "common/stats.rs"]
mod stats;

use std::path::{Path, PathBuf};

use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::{load_scene, Light, Material, SamplerKind, Scene};
use raystream::split::{Chunk, SampleRange};
use stats::{Comparison, ImageTest, PixelMoments, MITSUBA_FAILED_FRACTION};

/// Samples per pixel of one batch.
const SPP_PER_BATCH: u32 = 16;
/// Batches in a reference.
const REF_BATCHES: u32 = 128;
/// Batches a test renders.
const TEST_BATCHES: u32 = 4;
/// The probability that a correct render fails one image.
const FAMILY_ALPHA: f64 = 0.01;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn refs_dir() -> PathBuf {
    repo().join("tests/data/refs")
}

/// The scenes with references: the stem of the scene file in scenes/.
const SCENES: [&str; 3] = ["poolhall", "rtrt", "conference-drt"];

/// FNV-1a over the scene file's text, so a reference knows which scene it was made from.
fn scene_hash(path: &Path) -> String {
    let text = std::fs::read(path).unwrap();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Batches `first..first + count` of `scene` (each `SPP_PER_BATCH` samples), as moments.
fn render_batches(scene: &Scene, first: u32, count: u32) -> PixelMoments {
    let mut scene = scene.clone();
    scene.image.spp = (first + count) * SPP_PER_BATCH;
    let renderer = Renderer::new(&scene).unwrap();
    let mut acc = PixelMoments::accumulator(scene.image.width, scene.image.height, SPP_PER_BATCH);
    for k in first..first + count {
        let samples = SampleRange::new(k * SPP_PER_BATCH, (k + 1) * SPP_PER_BATCH).unwrap();
        acc.add(&render_samples(&renderer, samples));
    }
    acc.finish()
}

/// The mean of samples `samples` of every pixel (a chunk of the whole render, see `raystream::split`).
fn render_samples(renderer: &Renderer, samples: SampleRange) -> Vec<f32> {
    let chunk = Chunk { samples, ..renderer.whole() };
    let out = renderer.render_chunks(&Policy::RayType, &RenderOptions::default(), &[chunk]).unwrap();
    out.sums.resolve().rgb
}

#[test]
fn sample_ranges_add_up_to_the_full_render() {
    // The batches are slices of one render, distribution effects and all: rendering samples 0..8 and 8..16
    // separately and averaging gives the 16-sample render, to the film's rounding (2^-28 fixed point, then f32).
    let mut scene = stats::at_reference_size("rtrt", load("rtrt").unwrap());
    scene.image.width = 24;
    scene.image.height = 18;
    scene.image.spp = 16;
    let renderer = Renderer::new(&scene).unwrap();
    let full = renderer.render(&Policy::RayType, &RenderOptions::default()).unwrap().image.rgb;
    let a = render_samples(&renderer, SampleRange::new(0, 8).unwrap());
    let b = render_samples(&renderer, SampleRange::new(8, 16).unwrap());
    assert_ne!(a, b);
    for ((f, a), b) in full.iter().zip(&a).zip(&b) {
        assert!((f - 0.5 * (a + b)).abs() <= 1e-6 * f.abs().max(1.0), "{f} against ({a} + {b}) / 2");
    }
}

/// Loads scenes/NAME.toml, or explains why it cannot (the conference room needs ../shared).
fn load(name: &str) -> Result<Scene, String> {
    let path = repo().join(format!("scenes/{name}.toml"));
    load_scene(&path).map_err(|e| e.to_string())
}

/// Compares the scene (possibly altered by `change`) with its committed reference, rendered with the reference's
/// sampler: `TEST_BATCHES` batches against the reference's variance.
fn compare(name: &str, change: impl Fn(&mut Scene)) -> ImageTest {
    compare_with(name, change, Comparison::ReferenceVariance, TEST_BATCHES)
}

/// Compares the scene (possibly altered by `change`) with its committed reference: `batches` batches, by `how`.
fn compare_with(name: &str, change: impl Fn(&mut Scene), how: Comparison, batches: u32) -> ImageTest {
    let reference = PixelMoments::load(&refs_dir(), name).unwrap_or_else(|e| {
        panic!(
            "{e}: make the references with `cargo test --release --test drt_statistical -- --ignored make_references`"
        )
    });
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(refs_dir().join(format!("{name}.json"))).unwrap()).unwrap();
    let path = repo().join(format!("scenes/{name}.toml"));
    assert_eq!(
        meta["made"]["scene_hash"].as_str(),
        Some(scene_hash(&path).as_str()),
        "scenes/{name}.toml changed since its reference was made: check the change, then remake the references \
         (`cargo test --release --test drt_statistical -- --ignored make_references`)"
    );
    let mut scene = stats::at_reference_size(name, load(name).unwrap());
    change(&mut scene);
    let test = render_batches(&scene, REF_BATCHES, batches);
    ImageTest::compare(&test, &reference, how, FAMILY_ALPHA).tolerating(MITSUBA_FAILED_FRACTION)
}

/// Scales every light's power by `factor`: point lights' intensity, area lights' emitted radiance.
fn brighten_lights(scene: &mut Scene, factor: f32) {
    for light in &scene.lights {
        match light {
            Light::Point(_) => {}
            Light::Area(a) => match &mut scene.materials[a.material as usize].material {
                Material::Phong(p) => p.emission *= factor,
                Material::Glossy(g) => g.emission *= factor,
                _ => {}
            },
        }
    }
    for light in &mut scene.lights {
        if let Light::Point(p) = light {
            p.intensity *= factor;
        }
    }
}

/// A scene, its reference, and a change that must be caught.
fn check(name: &str, control: &str, change: impl Fn(&mut Scene)) {
    compare(name, |_| {}).assert_passed(&format!("drt-{name}"));
    let wrong = compare(name, change);
    assert!(
        !wrong.passed(),
        "{name}: the negative control ({control}) passed ({} pixels failed, {} tolerated; whole-image p {:?}): the \
         test has no power",
        wrong.failed_pixels().len(),
        wrong.tolerated,
        wrong.global_p
    );
    eprintln!(
        "{name}: negative control ({control}): {} pixels failed, whole-image p {:?}",
        wrong.failed_pixels().len(),
        wrong.global_p
    );
}

#[test]
fn poolhall_matches_its_reference() {
    check("poolhall", "the lens twice as wide", |s| s.camera.aperture *= 2.0);
}

#[test]
fn rtrt_matches_its_reference() {
    check("rtrt", "every glossy lobe half as sharp", half_as_sharp);
}

/// Halves every glossy lobe's exponent.
fn half_as_sharp(scene: &mut Scene) {
    for m in &mut scene.materials {
        if let Material::Glossy(g) = &mut m.material {
            g.ns *= 0.5;
        }
    }
}

/// Batches a test of another sampler than the reference's renders (512 samples per pixel): its own batch variance
/// goes into the comparison, and with fewer batches Welch's test has too few degrees of freedom to keep its power.
const OTHER_SAMPLER_BATCHES: u32 = 32;

/// A change to a scene (a negative control).
type Change = fn(&mut Scene);

/// Compares `name` rendered with `kind` (and `change`) with its Sobol' reference, by Welch's test: a sampler's
/// batches have their own variance, which the reference's (that of Sobol' batches, 16 points of one net) does not
/// bound. Applied to another sampler, the reference-variance test rejects even independent samples, which are
/// unbiased by construction (1294 of the pool hall's 6912 pixels, against 1324 for the stratified sampler): that,
/// not a bias of the sampler, was the stratified sampler's "known failure".
fn compare_sampler(name: &str, kind: SamplerKind, change: impl Fn(&mut Scene)) -> ImageTest {
    let change = |s: &mut Scene| {
        s.image.sampler = kind;
        change(s);
    };
    compare_with(name, change, Comparison::Welch, OTHER_SAMPLER_BATCHES)
}

/// The stratified, interleaved sampler and independent samples render the same images in expectation as Sobol'
/// points: their renders pass against the references; and with the stratified sampler a slightly wrong scene
/// still fails, so the test keeps its power with the test's own variance.
#[test]
fn the_other_samplers_match_the_references() {
    // Independent samples are unbiased by construction: their passing shows that the test, not only the sampler,
    // is right (the pool hall only, to spare the suite a render).
    for (name, kind) in [
        ("poolhall", SamplerKind::Stratified),
        ("rtrt", SamplerKind::Stratified),
        ("poolhall", SamplerKind::Independent),
    ] {
        compare_sampler(name, kind, |_| {}).assert_passed(&format!("drt-{name}-{kind}"));
    }
    let controls: [(&str, &str, Change); 2] = [
        ("poolhall", "the lens twice as wide", |s| s.camera.aperture *= 2.0),
        ("rtrt", "every glossy lobe half as sharp", half_as_sharp),
    ];
    for (name, control, change) in controls {
        let wrong = compare_sampler(name, SamplerKind::Stratified, change);
        assert!(
            !wrong.passed(),
            "{name}, stratified: the negative control ({control}) passed ({} pixels failed, {} tolerated): the \
             test has no power",
            wrong.failed_pixels().len(),
            wrong.tolerated
        );
        eprintln!("{name}, stratified: negative control ({control}): {} pixels failed", wrong.failed_pixels().len());
    }
}

#[test]
fn conference_drt_matches_its_reference() {
    match load("conference-drt") {
        Ok(_) => check("conference-drt", "the lights 4% brighter", |s| brighten_lights(s, 1.04)),
        // Without ../shared the scene cannot load; the test then checks that it says why, instead of skipping.
        Err(e) => assert!(e.contains("conference.obj") && e.contains("not found"), "{e}"),
    }
}

/// Makes the references (minutes): `cargo test --release --test drt_statistical -- --ignored make_references`.
#[test]
#[ignore]
fn make_references() {
    let commit = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(repo())
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    // RAYSTREAM_REFS=poolhall,rtrt remakes only those.
    let only = std::env::var("RAYSTREAM_REFS").ok();
    for name in SCENES.into_iter().filter(|n| only.as_deref().is_none_or(|o| o.split(',').any(|x| x == *n))) {
        let Ok(scene) = load(name) else {
            eprintln!("skipping {name}: it does not load here");
            continue;
        };
        let start = std::time::Instant::now();
        let m = render_batches(&stats::at_reference_size(name, scene), 0, REF_BATCHES);
        let made = serde_json::json!({
            "by": "cargo test --release --test drt_statistical -- --ignored make_references",
            "scene": format!("scenes/{name}.toml"),
            "scene_hash": scene_hash(&repo().join(format!("scenes/{name}.toml"))),
            "commit": commit,
            "samples": format!("0..{}", REF_BATCHES * SPP_PER_BATCH),
            "seconds": start.elapsed().as_secs_f64().round(),
        });
        m.save(&refs_dir(), name, made).unwrap();
        eprintln!("{name}: {}x{} in {:.0} s", m.width, m.height, start.elapsed().as_secs_f64());
    }
}
