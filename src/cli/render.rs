//! `raystream render`: load a scene (or take the embedded one), render it, write the image, print a summary.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use raystream::generate::PacketShape;
use raystream::output::{write_image, ImageFormat};
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::scene::{default_scene, load_scene};
use raystream::stream::RayType;

/// Arguments of `raystream render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    /// Scene file (.toml) or bare Wavefront OBJ; the embedded Whitted scene when omitted.
    scene: Option<PathBuf>,
    /// Output image; the extension picks the format (.exr linear float, .png 8-bit sRGB).
    #[arg(short, long, default_value = "raystream.png")]
    output: PathBuf,
    /// Image width in pixels (overrides the scene).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides the scene).
    #[arg(long)]
    height: Option<u32>,
    /// Samples per pixel (overrides the scene).
    #[arg(long)]
    spp: Option<u32>,
    /// Camera-ray packet, and the largest packet of secondary rays: 1x1, 2x2, 4x4, 8x8 or 16x16.
    #[arg(long, default_value = "8x8")]
    packet: PacketShape,
    /// How secondary rays are grouped into packets: ray-type, runs or single.
    #[arg(long, default_value = "ray-type")]
    policy: Policy,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Count the work (box and primitive tests, packet occupancy, stage times) and write every statistic to FILE
    /// as JSON. Implies --count.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// Count the work and show it in the summary's per-depth table (a separate build of the render loop; without
    /// it the counting code is not run at all).
    #[arg(long)]
    count: bool,
    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
}

/// Runs `raystream render`.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    // Refuse a bad output name before spending time on the render.
    ImageFormat::from_path(&args.output)?;
    let load_start = Instant::now();
    let mut scene = match &args.scene {
        Some(path) => load_scene(path)?,
        None => default_scene(),
    };
    if !args.quiet {
        for warning in &scene.warnings {
            eprintln!("warning: {warning}");
        }
    }
    scene.image.width = args.width.unwrap_or(scene.image.width);
    scene.image.height = args.height.unwrap_or(scene.image.height);
    scene.image.spp = args.spp.unwrap_or(scene.image.spp);
    let load_time = load_start.elapsed();
    let renderer = Renderer::new(&scene)?;
    let options = RenderOptions {
        packet: args.packet,
        threads: super::resolve_threads(args.threads),
        count_work: args.count || args.stats.is_some(),
        ..RenderOptions::default()
    };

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
    let output = renderer.render_with_progress(&args.policy, &options, &progress)?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    write_image(&args.output, output.image.width, output.image.height, &output.image.rgb)?;
    if let Some(path) = &args.stats {
        let report = raystream::stats::StatsFile {
            scene: args.scene.as_ref().map_or("default".to_string(), |p| p.display().to_string()),
            width: scene.image.width,
            height: scene.image.height,
            spp: scene.image.spp,
            policy: args.policy.name().to_string(),
            packet: args.packet.to_string(),
            threads: options.threads,
            render_seconds: output.elapsed.as_secs_f64(),
            ray_types: RayType::ALL.map(|k| k.name().to_string()).to_vec(),
            stats: output.stats.clone(),
        };
        report.write(path)?;
    }
    if !args.quiet {
        print_summary(&args, &scene, load_time, &renderer, &output, options.threads);
    }
    Ok(())
}

fn print_summary(
    args: &RenderArgs,
    scene: &raystream::scene::Scene,
    load_time: std::time::Duration,
    renderer: &Renderer,
    output: &RenderOutput,
    threads: usize,
) {
    let stats = &output.stats;
    let seconds = output.elapsed.as_secs_f64();
    let total = stats.total_rays();
    println!(
        "rendered {} ({}x{}, {} spp, {} triangles) -> {}",
        args.scene.as_ref().map_or("the default scene".to_string(), |p| p.display().to_string()),
        scene.image.width,
        scene.image.height,
        scene.image.spp,
        scene.geometry.len(),
        args.output.display()
    );
    println!(
        "policy {}, packet {}, threads {}: load {:.3} s, BVH build {:.3} s, render {:.3} s",
        args.policy.name(),
        args.packet,
        threads,
        load_time.as_secs_f64(),
        renderer.build_time().as_secs_f64(),
        seconds
    );
    println!("degenerate triangles dropped at load: {}", renderer.bvh().stats().degenerate);
    println!("{:<12} {:>12} {:>12} {:>10}", "rays", "traced", "hit", "per packet");
    for kind in RayType::ALL {
        let b = stats.by_type()[kind.index()];
        if b.rays > 0 {
            println!("{:<12} {:>12} {:>12} {:>10.1}", kind.name(), b.rays, b.hits, b.rays_per_packet());
        }
    }
    print!("{}", stats.table());
    println!(
        "{:<12} {:>12}   {:.2} Mrays/s, deepest bounce {}",
        "total",
        total,
        total as f64 / seconds.max(1e-9) / 1e6,
        stats.max_depth_reached().unwrap_or(0)
    );
}
