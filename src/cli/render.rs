//! `raystream render`: load a scene (or take the embedded one), render it, write the image, print a summary.
//!
//! Everything the command line can get wrong is checked before the scene is loaded: the output names (format,
//! folder, not an input), the sizes, the packet shape and the thread count.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use raystream::bvh::BuildQuality;
use raystream::generate::{PacketLayout, PacketShape};
use raystream::output::{check_output_path, write_image, ImageFormat};
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::render::{ChunksOutput, RenderOptions, Renderer};
use raystream::scene::{default_scene, load_scene, ImageSettings, SamplerKind, MAX_IMAGE_SIDE, MAX_SPP};
use raystream::split::part::{write_part, PartHeader};
use raystream::split::Chunk;
use raystream::stream::RayType;
use raystream::traverse::Kernel;

/// Arguments of `raystream render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Scene file (.toml) or bare Wavefront OBJ; the embedded Whitted scene when omitted.
    pub(crate) scene: Option<PathBuf>,
    /// Output image; the extension picks the format (.exr linear float, .png 8-bit sRGB).
    #[arg(short, long, value_name = "FILE", default_value = "raystream.png")]
    pub(crate) output: PathBuf,
    /// Image width in pixels, 1 to 16384 (overrides the scene).
    #[arg(long, value_name = "W", value_parser = super::u32_in_1_to(MAX_IMAGE_SIDE))]
    pub(crate) width: Option<u32>,
    /// Image height in pixels, 1 to 16384 (overrides the scene).
    #[arg(long, value_name = "H", value_parser = super::u32_in_1_to(MAX_IMAGE_SIDE))]
    pub(crate) height: Option<u32>,
    /// Samples per pixel, 1 to 65536 (overrides the scene).
    #[arg(long, value_name = "N", value_parser = super::u32_in_1_to(MAX_SPP))]
    pub(crate) spp: Option<u32>,
    /// The sampler of every random number (overrides the scene's `sampler`): sobol (Owen-scrambled Sobol', the
    /// default), stratified (jittered strata interleaved over 4x4 pixel tiles, each tile its own pattern) or
    /// independent. docs/sampling.md measures them.
    #[arg(long, value_name = "sobol|stratified|independent")]
    pub(crate) sampler: Option<SamplerKind>,
    /// Camera-ray packet in pixels, and the largest packet of secondary rays: any WxH of at most 256 rays with
    /// sides of at most 32 (a tile's side), e.g. 1x1, 4x4, 8x8, 16x16, 32x8.
    #[arg(long, value_name = "WxH", default_value = "8x8", value_parser = parse_packet)]
    pub(crate) packet: PacketShape,
    /// What a camera-ray packet holds: pixels (a WxH block of pixels at one sample each) or samples (up to W*H
    /// samples of one pixel, the paper's Table 3: 4, 16, 64 spp as 2x2, 4x4, 8x8 packets).
    #[arg(long, value_name = "pixels|samples", default_value = "pixels")]
    pub(crate) layout: PacketLayout,
    /// How secondary rays are grouped into packets: ray-type, runs or single.
    #[arg(long, value_name = "ray-type|runs|single", default_value = "ray-type")]
    pub(crate) policy: Policy,
    /// Traversal kernel: single, wide, packet, wide-packet (SIMD packets over the BVH8), hybrid (SIMD packets
    /// that go on ray by ray once few rays remain) or auto (the fastest measured: hybrid for packets of 4x4 and
    /// more, wide for 2x2 and 1x1 packets and the single policy). The image is the same with every kernel; the
    /// summary and --stats name the kernel that ran.
    #[arg(long, value_name = "single|wide|packet|wide-packet|hybrid|auto", default_value = "auto")]
    pub(crate) kernel: Kernel,
    /// SIMD path of the wide kernel: `auto` takes RAYSTREAM_ISA when set, else the widest this CPU has. The
    /// image is the same on every path.
    #[arg(long, value_name = "scalar|sse4.1|avx2|avx512|auto", default_value = "auto", value_parser = super::parse_isa)]
    pub(crate) isa: super::IsaChoice,
    /// Worker threads; 0 uses one per core. At most one per hardware thread: the work is CPU-bound, so more
    /// threads could not run at once and would only add scheduling. A larger number is lowered, with a warning.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub(crate) threads: usize,
    /// BVH build quality: fast, medium or high (spatial splits); docs/bvh.md measures what each costs and gives.
    #[arg(long, alias = "bvh", value_name = "fast|medium|high", default_value_t = BuildQuality::default(),
          value_parser = super::parse_quality)]
    pub(crate) bvh_quality: BuildQuality,
    /// Count the work (box and primitive tests, packet occupancy, stage times) and write every statistic to FILE
    /// as JSON. Implies --count.
    #[arg(long, value_name = "FILE")]
    pub(crate) stats: Option<PathBuf>,
    /// Count the work and show it in the per-depth table (a separate build of the render loop; without it the
    /// counting code is not run at all). Implies --verbose.
    #[arg(long)]
    pub(crate) count: bool,
    /// Show the full table per bounce depth and ray type after the summary.
    #[arg(short, long, conflicts_with = "quiet")]
    pub(crate) verbose: bool,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub(crate) quiet: bool,
    /// Render frames A..B (B exclusive; A..=B includes B; N is one frame) of the scene's animation as a numbered
    /// sequence: `-o out.exr` writes out.0001.exr, out.0002.exr, ... (four digits or more), and a run of `#` in the
    /// file name (`-o shot.###.png`) puts the number there, zero-padded to the run's length. Each frame has its own
    /// sampler key, so noise differs from frame to frame. With --crop, --samples or --part every frame's file is
    /// that part of the frame (a part file, .exr): `raystream merge --frames A..B` joins each frame's parts.
    #[arg(long, value_name = "A..B", value_parser = super::frames::parse_frames)]
    pub(crate) frames: Option<std::ops::Range<u32>>,
    /// A part of a split render: --crop, --samples, --part, --split.
    #[command(flatten)]
    pub(crate) part: super::part::PartArgs,
}

/// The rule `--packet` follows: [`PacketShape`]'s (at most [`raystream::ray::MAX_PACKET`] rays), and no side
/// longer than a tile's, since the generator cuts camera packets at tile edges and a longer side would never fill.
fn parse_packet(s: &str) -> Result<PacketShape, String> {
    let shape: PacketShape = s.parse()?;
    let tile = RenderOptions::default().tile_size;
    if shape.width > tile || shape.height > tile {
        return Err(format!("{shape} has a side longer than a tile's {tile} pixels"));
    }
    Ok(shape)
}

/// Runs `raystream render`.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    // Refuse bad output names before spending time on loading and rendering.
    check_output_path(&args.output)?;
    ImageFormat::from_path(&args.output)?;
    args.part.check_output(&args.output)?;
    if let Some(stats) = &args.stats {
        check_output_path(stats)?;
        super::refuse_same_file("--stats", stats, &[("-o", &args.output)])?;
        if let Some(scene) = &args.scene {
            super::refuse_same_file("--stats", stats, &[("the scene", scene)])?;
        }
    }
    // With every image setting given, their product can be checked before loading too.
    if let (Some(width), Some(height), Some(spp)) = (args.width, args.height, args.spp) {
        ImageSettings { width, height, spp, sampler: SamplerKind::default() }.validate().map_err(anyhow::Error::msg)?;
    }
    // The kernel and SIMD path: one this build or CPU lacks is refused before loading.
    let arch = args.isa.arch()?;
    RenderOptions { kernel: args.kernel, ..RenderOptions::default() }.resolved_kernel_checked(&Policy::RayType)?;
    let threads = if args.quiet { super::capped_threads(args.threads).0 } else { super::resolve_threads(args.threads) };
    if let Some(frames) = args.frames.clone() {
        return super::frames::run(&args, frames, threads, arch);
    }

    let load_start = Instant::now();
    let mut scene = match &args.scene {
        Some(path) => load_scene(path)?,
        None => default_scene(),
    };
    scene.image.width = args.width.unwrap_or(scene.image.width);
    scene.image.height = args.height.unwrap_or(scene.image.height);
    scene.image.spp = args.spp.unwrap_or(scene.image.spp);
    scene.image.sampler = args.sampler.unwrap_or(scene.image.sampler);
    let load_time = load_start.elapsed();
    let chunks = args.part.chunks(&scene.image)?;
    let scene_name = args.scene.as_ref().map_or("the default scene".to_string(), |p| p.display().to_string());
    if !args.quiet {
        for warning in &scene.warnings {
            eprintln!("warning: {warning}");
        }
        say!(
            "load   {:>8.3} s  {scene_name}: {} triangles, {}x{} at {} spp, sampler {}",
            load_time.as_secs_f64(),
            scene.geometry.len(),
            scene.image.width,
            scene.image.height,
            scene.image.spp,
            scene.image.sampler.name()
        );
    }

    // The BVH build runs on the same number of threads as the render, so `--threads 1` means one thread throughout.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start {threads} worker threads: {e}"))?;
    let mut renderer = pool.install(|| Renderer::with_build_quality(&scene, args.bvh_quality))?;
    renderer.set_isa(arch.isa())?;
    if !args.quiet {
        let s = renderer.bvh().stats();
        let left_out =
            if s.degenerate > 0 { format!(", {} degenerate triangles left out", s.degenerate) } else { String::new() };
        say!(
            "build  {:>8.3} s  BVH ({}) of {} nodes, depth {}, SAH cost {:.1}{left_out}",
            s.build_time.as_secs_f64(),
            s.quality,
            s.nodes,
            s.max_depth,
            s.sah_cost
        );
        for line in renderer.plan().summary().lines() {
            say!("plan   {line}");
        }
    }
    // A batch of one camera packet must leave room in a queue for `branching` children of each of its rays, so
    // `glossy_samples` up to its limit works at any `--packet`: the queues grow with the branching instead of the
    // render being refused (the image does not depend on the capacity).
    let options = render_options(&args, &renderer, threads);
    let output = render_with_bar(&renderer, &args, &options, chunks.as_deref())?;
    match &chunks {
        None => {
            let image = output.sums.resolve();
            write_image(&args.output, image.width, image.height, &image.rgb)?;
        }
        Some(chunks) => write_part(&args.output, &PartHeader::new(&scene, &options, chunks.clone()), &output.sums)?,
    }
    if let Some(path) = &args.stats {
        let seconds = output.elapsed.as_secs_f64();
        stats_file(&args, &scene, &options, &renderer, seconds, output.stats.clone(), Vec::new()).write(path)?;
    }
    if !args.quiet {
        print_summary(&args, &options, renderer.bvh().isa(), &output, chunks.as_deref());
    }
    Ok(())
}

/// Renders `chunks` (the whole image when `None`), with a progress bar on stderr when it is a terminal.
pub(crate) fn render_with_bar(
    renderer: &Renderer,
    args: &RenderArgs,
    options: &RenderOptions,
    chunks: Option<&[Chunk]>,
) -> anyhow::Result<ChunksOutput> {
    let bar = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} tiles, eta {eta}")
                .expect("the template is valid")
                .progress_chars("=> "),
        );
        bar
    });
    let progress = |done: usize, total: usize| {
        if let Some(bar) = &bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        }
    };
    let whole = [renderer.whole()];
    let output = renderer.render_chunks_with_progress(&args.policy, options, chunks.unwrap_or(&whole), &progress)?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    Ok(output)
}

/// The depths at which rays were traced, compactly: `depth 0` or `depths 0-12`.
pub(crate) fn depths_reached(max: Option<u32>) -> String {
    match max {
        None => "no rays".to_string(),
        Some(0) => "depth 0".to_string(),
        Some(d) => format!("depths 0-{d}"),
    }
}

/// The summary after the render: a line of timings, rays per type, and with `--verbose`, `--count` or `--stats` the
/// full table per depth and type.
fn print_summary(
    args: &RenderArgs,
    options: &RenderOptions,
    isa: raystream::simd::Isa,
    output: &ChunksOutput,
    chunks: Option<&[Chunk]>,
) {
    let stats = &output.stats;
    let seconds = output.elapsed.as_secs_f64();
    let total = stats.total_rays();
    say!(
        "render {seconds:>8.3} s  {}policy {}, packet {} {}, kernel {}, {}: {total} rays, {:.2} Mrays/s, {}",
        output.cpu.map_or(String::new(), |c| format!("(cpu {:.3} s)  ", c.as_secs_f64())),
        args.policy.name(),
        options.packet,
        options.layout,
        options.resolved_kernel(&args.policy).label(isa),
        super::threads_label(options.threads),
        total as f64 / seconds.max(1e-9) / 1e6,
        depths_reached(stats.max_depth_reached())
    );
    say!("{:<17} {:>12} {:>12} {:>10}", "rays", "traced", "hit", "per packet");
    for kind in RayType::ALL {
        let b = stats.by_type()[kind.index()];
        if b.rays > 0 {
            say!("{:<17} {:>12} {:>12} {:>10.1}", kind.name(), b.rays, b.hits, b.rays_per_packet());
        }
    }
    if stats.rejected_contributions > 0 {
        say!("{} film contributions were not finite and were left out", stats.rejected_contributions);
    }
    if args.verbose || args.count || args.stats.is_some() {
        say!("peak rays in flight in a tile: {}", stats.peak_rays_in_flight);
        say!("{}", stats.table().trim_end());
    }
    if let Some(chunks) = chunks {
        say!("part   {}", raystream::split::describe(chunks, 4));
    }
    say!("wrote {}", args.output.display());
    if let Some(path) = &args.stats {
        say!("wrote {}", path.display());
    }
}

/// The statistics file of a render of `scene` by `renderer` with `options`: `render_seconds` and `stats` of the
/// whole render (every frame's summed for `--frames`, whose `frames` are its records; none for a still).
pub(super) fn stats_file(
    args: &RenderArgs,
    scene: &raystream::scene::Scene,
    options: &RenderOptions,
    renderer: &Renderer,
    render_seconds: f64,
    stats: raystream::stats::Stats,
    frames: Vec<raystream::stats::FrameRecord>,
) -> raystream::stats::StatsFile {
    raystream::stats::StatsFile {
        scene: args.scene.as_ref().map_or("default".to_string(), |p| p.display().to_string()),
        width: scene.image.width,
        height: scene.image.height,
        spp: scene.image.spp,
        sampler: scene.image.sampler.name().to_string(),
        policy: args.policy.name().to_string(),
        packet: args.packet.to_string(),
        layout: args.layout.to_string(),
        threads: options.threads,
        kernel: options.resolved_kernel(&args.policy).name().to_string(),
        isa: renderer.bvh().isa().name().to_string(),
        render_seconds,
        bvh: renderer.bvh().stats().into(),
        ray_types: RayType::ALL.map(|k| k.name().to_string()).to_vec(),
        plan: Some(renderer.plan().clone()),
        stats,
        frames,
    }
}

/// The render options of the command line for `renderer`'s plan (one frame's, for `--frames`).
pub(super) fn render_options(args: &RenderArgs, renderer: &Renderer, threads: usize) -> RenderOptions {
    RenderOptions {
        layout: args.layout,
        threads,
        kernel: args.kernel,
        count_work: args.count || args.stats.is_some(),
        ..RenderOptions::for_plan(renderer.plan(), args.packet)
    }
}
