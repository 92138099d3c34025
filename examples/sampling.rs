//! The measurements of docs/sampling.md: RMSE against samples per pixel for the three samplers (independent,
//! stratified with interleaving, Owen-scrambled Sobol'), on analytic integrands and on the distribution scenes
//! against their committed high-spp references, and the cost per sample of each.
//!
//! ```sh
//! scripts/sampling.sh                       # this, then the plot
//! cargo run --release --example sampling -- docs/sampling    # this alone: results.md and results.csv there
//! ```
//!
//! **Full scenes.** Each scene is rendered at its reference's size (`tests/drt_statistical.rs`) at 1, 4, 16, 64
//! and 256 spp with each sampler (conference-drt too with `RAYSTREAM_SAMPLING_CONFERENCE=1`), and compared pixel by pixel with the reference mean (2,048 Sobol' samples). The
//! Sobol' renders take samples `2048..2048 + spp` (an aligned power-of-two block, as stratified as `0..spp`), so
//! they share no sample with the reference; the other samplers' values are unrelated to the reference's anyway.
//! The reference is itself noisy: its mean squared error, estimated from its batch variance, is subtracted from
//! each render's, and given as the "floor" (an RMSE below it cannot be measured).
//!
//! **Cost.** The time per sample: each sampler renders rtrt at 64 spp `ROUNDS` times, interleaved, and the
//! median is given as a ratio to Sobol's; and the nanoseconds of one `Sampler::sample_2d` call, the median of
//! `ROUNDS` interleaved runs.

#[path = "../tests/common/stats.rs"]
mod stats;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::rng::{analytic_rmse, Dimension, PathKey, Sampler, SamplerKind};
use raystream::scene::{load_scene, Scene};
use raystream::split::{Chunk, SampleRange};
use raystream::stream::RayType;
use stats::PixelMoments;

/// Sample counts of the tables.
const SPP: [u32; 5] = [1, 4, 16, 64, 256];
/// Samplers, in table order.
const KINDS: [SamplerKind; 3] = [SamplerKind::Independent, SamplerKind::Stratified, SamplerKind::Sobol];
/// Timing rounds (the median is reported).
const ROUNDS: usize = 5;
/// Pixels of the analytic table.
const ANALYTIC_PIXELS: u32 = 16_384;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The scene's render of `spp` samples per pixel with `kind`, as RGB per pixel.
fn render(scene: &Scene, kind: SamplerKind, spp: u32) -> Vec<f32> {
    let mut scene = scene.clone();
    scene.image.sampler = kind;
    // Sobol' samples past the reference's 2,048 (see the module notes); one sample is the pixel centre for all.
    let first = if kind == SamplerKind::Sobol && spp > 1 { 2048 } else { 0 };
    scene.image.spp = if first > 0 { 4096 } else { spp };
    let renderer = Renderer::new(&scene).expect("the scene renders");
    let chunk = Chunk { samples: SampleRange::new(first, first + spp).unwrap(), ..renderer.whole() };
    let out = renderer.render_chunks(&Policy::RayType, &RenderOptions::default(), &[chunk]).expect("render");
    out.sums.resolve().rgb
}

fn main() {
    let out_dir = std::env::args().nth(1).map_or_else(|| repo().join("docs/sampling"), PathBuf::from);
    std::fs::create_dir_all(&out_dir).expect("create the output folder");
    let mut md = String::new();
    let mut csv = String::from("case,sampler,spp,rmse,floor\n");
    let machine = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap().trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    writeln!(
        md,
        "Made by `scripts/sampling.sh` (`cargo run --release --example sampling`) on {machine}, {cores} threads.\n"
    )
    .unwrap();

    // Analytic integrands.
    writeln!(md, "### Analytic integrands ({ANALYTIC_PIXELS} pixels, RMSE of the pixel estimate)\n").unwrap();
    writeln!(md, "| spp | smooth: independent | stratified | sobol | edge: independent | stratified | sobol |")
        .unwrap();
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|").unwrap();
    for spp in SPP {
        let r = KINDS.map(|k| analytic_rmse(k, spp, ANALYTIC_PIXELS));
        writeln!(
            md,
            "| {spp} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} |",
            r[0][0], r[1][0], r[2][0], r[0][1], r[1][1], r[2][1]
        )
        .unwrap();
        for (k, kind) in KINDS.iter().enumerate() {
            writeln!(csv, "smooth,{kind},{spp},{:e},0", r[k][0]).unwrap();
            writeln!(csv, "edge,{kind},{spp},{:e},0", r[k][1]).unwrap();
        }
    }

    // Full scenes against their references.
    // The conference room (331k triangles, ../shared) takes most of an hour on a loaded 2-core machine: only on
    // request.
    let conference = std::env::var_os("RAYSTREAM_SAMPLING_CONFERENCE").is_some();
    for name in ["poolhall", "rtrt"].into_iter().chain(conference.then_some("conference-drt")) {
        let scene = match load_scene(&repo().join(format!("scenes/{name}.toml"))) {
            Ok(s) => stats::at_reference_size(name, s),
            Err(e) => {
                writeln!(md, "\n{name}: not measured ({e})").unwrap();
                eprintln!("{name}: skipped: {e}");
                continue;
            }
        };
        let reference = PixelMoments::load(&repo().join("tests/data/refs"), name).expect("the reference loads");
        assert_eq!((reference.width, reference.height), (scene.image.width, scene.image.height), "{name}: size");
        let floor2 = reference.var.iter().sum::<f64>() / reference.var.len() as f64 / f64::from(reference.batches);
        let start = Instant::now();
        writeln!(
            md,
            "\n### {name} ({}x{}, RMSE per pixel and channel against the reference; its floor {:.2e})\n",
            scene.image.width,
            scene.image.height,
            floor2.sqrt()
        )
        .unwrap();
        writeln!(md, "| spp | independent | stratified | sobol | stratified / independent | sobol / independent |")
            .unwrap();
        writeln!(md, "|---:|---:|---:|---:|---:|---:|").unwrap();
        let mut lags = Vec::new();
        for spp in SPP {
            let r = KINDS.map(|kind| {
                let img = render(&scene, kind, spp);
                if spp == LAG_SPP {
                    lags.push((kind, error_lag_correlation(&img, &reference.mean, scene.image.width as usize)));
                }
                let mse = img.iter().zip(&reference.mean).map(|(&a, &b)| (f64::from(a) - b).powi(2)).sum::<f64>()
                    / img.len() as f64;
                (mse - floor2).max(0.0).sqrt()
            });
            writeln!(
                md,
                "| {spp} | {:.3e} | {:.3e} | {:.3e} | {:.2} | {:.2} |",
                r[0],
                r[1],
                r[2],
                r[1] / r[0],
                r[2] / r[0]
            )
            .unwrap();
            for (k, kind) in KINDS.iter().enumerate() {
                writeln!(csv, "{name},{kind},{spp},{:e},{:e}", r[k], floor2.sqrt()).unwrap();
            }
        }
        writeln!(
            md,
            "\nCorrelation of the errors (against the reference, summed over channels) of pixels 1 to {MAX_LAG} apart \
             along a row, at {LAG_SPP} spp:\n"
        )
        .unwrap();
        writeln!(md, "| sampler |{}", (1..=MAX_LAG).map(|d| format!(" {d} |")).collect::<String>()).unwrap();
        writeln!(md, "|---|{}", "---:|".repeat(MAX_LAG)).unwrap();
        for (kind, c) in &lags {
            writeln!(md, "| {kind} |{}", c.iter().map(|x| format!(" {x:+.3} |")).collect::<String>()).unwrap();
        }
        eprintln!("{name}: {:.0} s", start.elapsed().as_secs_f64());
    }

    // Cost per sample.
    let rtrt = stats::at_reference_size("rtrt", load_scene(&repo().join("scenes/rtrt.toml")).expect("rtrt loads"));
    let mut render_s = vec![Vec::new(); KINDS.len()];
    let mut call_ns = vec![Vec::new(); KINDS.len()];
    const CALLS: u32 = 1 << 22;
    for _ in 0..ROUNDS {
        for (k, &kind) in KINDS.iter().enumerate() {
            let mut scene = rtrt.clone();
            (scene.image.sampler, scene.image.spp) = (kind, 64);
            let renderer = Renderer::new(&scene).unwrap();
            let out = renderer.render(&Policy::RayType, &RenderOptions::default()).unwrap();
            render_s[k].push(out.elapsed.as_secs_f64());
            let sampler = Sampler::new(kind, 640);
            let key = PathKey::ROOT.child(RayType::AreaShadow, 3);
            let start = Instant::now();
            let mut acc = 0.0f32;
            for i in 0..CALLS {
                let (u, v) = sampler.sample_2d(std::hint::black_box(i >> 6), i & 63, 64, key, Dimension::Light(0));
                acc += u + v;
            }
            std::hint::black_box(acc);
            call_ns[k].push(start.elapsed().as_secs_f64() * 1e9 / f64::from(CALLS));
        }
    }
    let render_m: Vec<f64> = render_s.into_iter().map(median).collect();
    let call_m: Vec<f64> = call_ns.into_iter().map(median).collect();
    writeln!(md, "\n### Cost (medians of {ROUNDS} interleaved rounds, one run)\n").unwrap();
    writeln!(md, "| sampler | rtrt 48x36 at 64 spp, s | time / sobol's | one `sample_2d`, ns |").unwrap();
    writeln!(md, "|---|---:|---:|---:|").unwrap();
    for (k, kind) in KINDS.iter().enumerate() {
        writeln!(md, "| {kind} | {:.3} | {:.3} | {:.1} |", render_m[k], render_m[k] / render_m[2], call_m[k]).unwrap();
    }
    write(&out_dir.join("results.md"), &md);
    write(&out_dir.join("results.csv"), &csv);
    print!("{md}");
}

/// Samples per pixel of the error-correlation table.
const LAG_SPP: u32 = 16;
/// The longest lag of the error-correlation table (two interleaving tiles).
const MAX_LAG: usize = 8;

/// The correlation of the render's per-pixel errors (`img` against `reference`, RGB summed) between pixels `d`
/// apart along a row, for `d` in `1..=MAX_LAG`: an interleaving pattern that repeats with the tile shows as a peak
/// at 4 and 8.
fn error_lag_correlation(img: &[f32], reference: &[f64], width: usize) -> Vec<f64> {
    let e: Vec<f64> =
        img.chunks(3).zip(reference.chunks(3)).map(|(a, b)| (0..3).map(|c| f64::from(a[c]) - b[c]).sum()).collect();
    let height = e.len() / width;
    (1..=MAX_LAG)
        .map(|d| {
            let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
            for y in 0..height {
                for x in 0..width.saturating_sub(d) {
                    let (a, b) = (e[y * width + x], e[y * width + x + d]);
                    (sxy, sxx, syy) = (sxy + a * b, sxx + a * a, syy + b * b);
                }
            }
            sxy / (sxx * syy).sqrt().max(f64::MIN_POSITIVE)
        })
        .collect()
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    eprintln!("wrote {}", path.display());
}
