//! `raystream render --frames A..B`: an animation rendered as a numbered image sequence.
//!
//! Every input and output is checked before the first frame renders: the output names of all frames (their folder,
//! their format, none of them an input), every mesh-sequence file the frames read (parsed, with its topology
//! checked against the scene's), and the statistics file. A frame is written through a temporary file renamed into
//! place, as a still is, so a failure leaves the frames before it complete and no partial file.
//!
//! With `--crop`, `--samples` or `--part`, every frame renders that part and its file is a part file: a render
//! farm splits an animation by frames, by parts of each frame or both, and `raystream merge --frames` joins each
//! frame's parts into its image. A part's header holds its frame (through the scene's hash, which covers the
//! frame), so parts of different frames refuse to merge.

use std::io::IsTerminal;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use raystream::output::{check_output_path, write_image, ImageFormat};
use raystream::policy::AssemblyPolicy;
use raystream::render::{follow_frame, FrameUpdate, RenderOptions, Renderer};
use raystream::scene::motion::{frame_path, Animation};
use raystream::scene::{load_animated, Scene};
use raystream::split::part::{write_part, PartHeader};
use raystream::stats::FrameRecord;

use super::render::RenderArgs;

/// Most frames one `--frames` range may hold (over an hour at 24 frames per second).
pub const MAX_FRAMES: u32 = 100_000;

/// Parses `--frames`: `A..B` (B exclusive, as `--samples`), `A..=B` (B included) or `N` (frame N alone).
pub fn parse_frames(s: &str) -> Result<Range<u32>, String> {
    let s = s.trim();
    let number = |t: &str| {
        t.trim().parse::<u32>().map_err(|_| format!("'{s}' is not A..B, A..=B or N with whole frame numbers"))
    };
    let range = if let Some((a, b)) = s.split_once("..=") {
        let (a, b) = (number(a)?, number(b)?);
        let end =
            b.checked_add(1).ok_or_else(|| format!("{s}: frame {b} is the largest number; it has no successor"))?;
        if b < a {
            return Err(format!("{s} is empty: the last frame comes before the first"));
        }
        a..end
    } else if let Some((a, b)) = s.split_once("..") {
        let (a, b) = (number(a)?, number(b)?);
        if b <= a {
            let hint = if b == a { format!(" ({a}..{} or {a}..={a} is frame {a})", a + 1) } else { String::new() };
            return Err(format!("{s} is empty: B is exclusive and must be greater than A{hint}"));
        }
        a..b
    } else {
        let n = number(s)?;
        n..n.checked_add(1).ok_or_else(|| format!("frame {n} is too large"))?
    };
    if range.len() > MAX_FRAMES as usize {
        return Err(format!("{s} is {} frames, more than the {MAX_FRAMES} one run renders", range.len()));
    }
    Ok(range)
}

/// The image file of `frame`: the output with its last run of `#` replaced by the number, zero-padded to the run's
/// length, or without `#`, the number zero-padded to `width` digits before the extension (`out.0007.exr`).
pub fn frame_file(output: &Path, frame: u32, width: usize) -> PathBuf {
    if let Some(p) = frame_path(output, frame) {
        return p;
    }
    let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = output.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    output.with_file_name(format!("{stem}.{frame:0width$}{ext}"))
}

/// Digits of the numbers in file names without `#`: four, or as many as the last frame needs.
pub(super) fn digits(frames: &Range<u32>) -> usize {
    (frames.end - 1).to_string().len().max(4)
}

/// What one frame took and traced, for its summary line and the statistics file.
struct FrameRun {
    frame: u32,
    file: PathBuf,
    update: FrameUpdate,
    output: raystream::render::ChunksOutput,
    plan: raystream::plan::RenderPlan,
}

/// Runs `raystream render --frames`.
pub fn run(args: &RenderArgs, frames: Range<u32>, threads: usize, arch: raystream::simd::Arch) -> anyhow::Result<()> {
    let width = digits(&frames);
    let files: Vec<PathBuf> = frames.clone().map(|f| frame_file(&args.output, f, width)).collect();
    // The names of every frame, before anything is loaded: one folder, one format, but every name is checked (a
    // `#` pattern may name a folder in some frames).
    for file in &files {
        check_output_path(file)?;
        ImageFormat::from_path(file)?;
        args.part.check_output(file)?;
    }
    if let Some(stats) = &args.stats {
        for file in &files {
            super::refuse_same_file("--stats", stats, &[("a frame's image", file)])?;
        }
    }
    let load_start = Instant::now();
    let (mut scene, animation) = match &args.scene {
        Some(path) => load_animated(path)?,
        None => (raystream::scene::default_scene(), Animation::default()),
    };
    scene.image.width = args.width.unwrap_or(scene.image.width);
    scene.image.height = args.height.unwrap_or(scene.image.height);
    scene.image.spp = args.spp.unwrap_or(scene.image.spp);
    scene.image.sampler = args.sampler.unwrap_or(scene.image.sampler);
    scene.image.validate().map_err(anyhow::Error::msg)?;
    // The same part of every frame (the image settings do not change from frame to frame).
    let chunks = args.part.chunks(&scene.image)?;
    // No frame may overwrite an input: the scene or a mesh-sequence file.
    let inputs = animation.sequence_files(frames.clone());
    for file in &files {
        if let Some(scene_path) = &args.scene {
            super::refuse_same_file("-o", file, &[("the scene", scene_path)])?;
        }
        for input in &inputs {
            super::refuse_same_file("-o", file, &[("a mesh-sequence file", input)])?;
        }
    }
    // Every mesh-sequence file the frames read, parsed and checked now: a typo costs a second, not a render.
    let deformations = animation.load_sequences(frames.clone())?;
    let load_time = load_start.elapsed();
    let scene_name = args.scene.as_ref().map_or("the default scene".to_string(), |p| p.display().to_string());
    if !args.quiet {
        for warning in &scene.warnings {
            eprintln!("warning: {warning}");
        }
        if animation.is_still() {
            eprintln!("warning: {scene_name} has no motion: every frame is the same picture, with its own noise");
        }
        if let Some((first, last)) = animation.frames {
            if frames.start < first || frames.end - 1 > last {
                eprintln!(
                    "warning: frames {}..{} reach outside the scene's [animation] frames [{first}, {last}]",
                    frames.start, frames.end
                );
            }
        }
        say!(
            "load   {:>8.3} s  {scene_name}: {} triangles, {}x{} at {} spp, {} frames ({} to {}){}",
            load_time.as_secs_f64(),
            scene.geometry.len(),
            scene.image.width,
            scene.image.height,
            scene.image.spp,
            frames.len(),
            files[0].display(),
            files[files.len() - 1].display(),
            if inputs.is_empty() { String::new() } else { format!(", {} mesh-sequence files checked", inputs.len()) }
        );
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start {threads} worker threads: {e}"))?;
    let bar = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = ProgressBar::new(frames.len() as u64);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} frames, eta {eta} {msg}")
                .expect("the template is valid")
                .progress_chars("=> "),
        );
        bar
    });
    let mut renderer: Option<Renderer> = None;
    let mut runs: Vec<FrameRun> = Vec::with_capacity(frames.len());
    let mut options = None;
    for (frame, file) in frames.clone().zip(&files) {
        let moved = animation.pose(&mut scene, frame, &deformations);
        let update = pool.install(|| follow_frame(&mut renderer, &scene, moved, args.bvh_quality))?;
        let r = renderer.as_mut().expect("follow_frame leaves a renderer");
        r.set_isa(arch.isa())?;
        let opts = super::render::render_options(args, r, threads);
        let progress = |done: usize, total: usize| {
            if let Some(bar) = &bar {
                bar.set_message(format!("frame {frame}: {done}/{total} tiles"));
            }
        };
        let whole = [r.whole()];
        let output =
            r.render_chunks_with_progress(&args.policy, &opts, chunks.as_deref().unwrap_or(&whole), &progress)?;
        match &chunks {
            None => {
                let image = output.sums.resolve();
                write_image(file, image.width, image.height, &image.rgb)?;
            }
            Some(chunks) => write_part(file, &PartHeader::new(&scene, &opts, chunks.clone()), &output.sums)?,
        }
        let run = FrameRun { frame, file: file.clone(), update, output, plan: r.plan().clone() };
        if !args.quiet {
            let line = frame_line(&run);
            match &bar {
                Some(bar) => bar.println(line),
                None => say!("{line}"),
            }
        }
        if let Some(bar) = &bar {
            bar.inc(1);
        }
        runs.push(run);
        options = Some(opts);
    }
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let options = options.expect("a frame range is never empty");
    let renderer = renderer.expect("a frame range is never empty");
    if let Some(path) = &args.stats {
        write_stats(path, args, &scene, &options, &renderer, &runs)?;
    }
    if !args.quiet {
        let seconds: f64 = runs.iter().map(|r| r.output.elapsed.as_secs_f64()).sum();
        let rays: u64 = runs.iter().map(|r| r.output.stats.total_rays()).sum();
        say!(
            "frames {seconds:>8.3} s  {} frames, policy {}, packet {} {}, kernel {}, {}: {rays} rays, {:.2} Mrays/s \
             on average",
            runs.len(),
            args.policy.name(),
            options.packet,
            options.layout,
            options.resolved_kernel(&args.policy).label(renderer.bvh().isa()),
            super::threads_label(options.threads),
            rays as f64 / seconds.max(1e-9) / 1e6,
        );
        say!("wrote {} to {}", files[0].display(), files[files.len() - 1].display());
        if let Some(path) = &args.stats {
            say!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// `frame 0003  render 0.412 s, BVH refit (SAH ratio 1.020) 0.010 s: 123456 rays, 3.00 Mrays/s, motion blur -> out.0003.exr`.
fn frame_line(run: &FrameRun) -> String {
    let seconds = run.output.elapsed.as_secs_f64();
    let rays = run.output.stats.total_rays();
    let blur = if run.plan.effects.motion_blur { ", motion blur" } else { "" };
    format!(
        "frame {:>5}  render {seconds:>7.3} s, BVH {} {:.3} s: {rays} rays, {:.2} Mrays/s, {}{blur} -> {}",
        run.frame,
        run.update.label(),
        run.update.time.as_secs_f64(),
        rays as f64 / seconds.max(1e-9) / 1e6,
        super::render::depths_reached(run.output.stats.max_depth_reached()),
        run.file.display()
    )
}

/// The statistics of the whole sequence (`stats`: every frame's summed) and of each frame (`frames`).
fn write_stats(
    path: &Path,
    args: &RenderArgs,
    scene: &Scene,
    options: &RenderOptions,
    renderer: &Renderer,
    runs: &[FrameRun],
) -> anyhow::Result<()> {
    let mut total = raystream::stats::Stats { work_counted: options.count_work, ..Default::default() };
    for r in runs {
        total.merge(&r.output.stats);
    }
    let frames = runs
        .iter()
        .map(|r| FrameRecord {
            frame: r.frame,
            file: r.file.display().to_string(),
            render_seconds: r.output.elapsed.as_secs_f64(),
            bvh_update: r.update.label(),
            bvh_update_seconds: r.update.time.as_secs_f64(),
            refit_seconds: r.update.report.map_or(0.0, |u| u.refit_time.as_secs_f64()),
            rebuild_seconds: r.update.report.map_or(0.0, |u| u.rebuild_time.as_secs_f64()),
            sah_cost: r.update.report.map(|u| u.sah_cost),
            plan: r.plan.clone(),
            stats: r.output.stats.clone(),
        })
        .collect();
    let seconds = runs.iter().map(|r| r.output.elapsed.as_secs_f64()).sum();
    super::render::stats_file(args, scene, options, renderer, seconds, total, frames).write(path)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_parse_as_documented() {
        assert_eq!(parse_frames("1..5"), Ok(1..5));
        assert_eq!(parse_frames("1..=5"), Ok(1..6));
        assert_eq!(parse_frames("7"), Ok(7..8));
        assert_eq!(parse_frames("5..2"), Err("5..2 is empty: B is exclusive and must be greater than A".into()));
        assert_eq!(
            parse_frames("0..0"),
            Err("0..0 is empty: B is exclusive and must be greater than A (0..1 or 0..=0 is frame 0)".into())
        );
        assert_eq!(parse_frames("5..=2"), Err("5..=2 is empty: the last frame comes before the first".into()));
        assert_eq!(
            parse_frames("0..4000000000"),
            Err("0..4000000000 is 4000000000 frames, more than the 100000 one run renders".into())
        );
        assert!(parse_frames("0..99999999999").unwrap_err().contains("whole frame numbers"));
        assert!(parse_frames("a..b").unwrap_err().contains("whole frame numbers"));
        assert!(parse_frames("-1..3").unwrap_err().contains("whole frame numbers"));
    }

    #[test]
    fn frame_files_are_numbered_before_the_extension_or_at_the_hashes() {
        let f = |o: &str, n, w| frame_file(Path::new(o), n, w).display().to_string();
        assert_eq!(f("out.exr", 7, 4), "out.0007.exr");
        assert_eq!(f("dir/shot.png", 12345, 5), "dir/shot.12345.png");
        assert_eq!(f("shot.###.png", 7, 4), "shot.007.png");
        assert_eq!(f("shot_#.png", 12, 4), "shot_12.png");
        assert_eq!(digits(&(0..10)), 4);
        assert_eq!(digits(&(0..100_001)), 6);
    }
}
