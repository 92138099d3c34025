//! `raystream bench`: the assembly-policy benchmark (measured by `raystream::bench`), writing a report folder.

use std::path::{Path, PathBuf};

use raystream::bench::{self, BenchClock, BenchKernels, BenchScene, BenchSettings, DrtSettings, Mode};
use raystream::bvh::BuildQuality;
use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::render::RenderOptions;
use raystream::scene::{default_scene, load_scene, SamplerKind};
use raystream::traverse::Kernel;
use raystream::Error;

use super::at_least_one;
use crate::report::{self, bench::DRT_REPORT_FILES, bench::REPORT_FILES, machine::Machine};

/// Arguments of `raystream bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Report folder, created if missing. An existing folder is fine: the report's files in it are replaced, other
    /// files are left alone.
    #[arg(long, default_value = "bench-report")]
    out: PathBuf,
    /// Folder of scene files (*.toml) to sweep [default: scenes; with --quick, the embedded scene only]. Scenes
    /// whose meshes are missing (e.g. ../shared) are skipped with a note; a folder that cannot be read or has no
    /// scene that loads is an error.
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Image width; the height keeps each scene's aspect ratio [default: 256; with --quick, 32].
    #[arg(long, value_parser = at_least_one::<u32>)]
    width: Option<u32>,
    /// Timed repetitions per configuration; medians are reported [default: 3; with --quick, 1].
    #[arg(long, value_parser = at_least_one::<usize>)]
    reps: Option<usize>,
    /// Worker threads (default 1: the paper's figures are per core; 0 uses every core; capped at the hardware
    /// threads with a warning).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Traversal kernel of every configuration with packets: hybrid (SIMD packets over the BVH8 that go on ray by
    /// ray once few rays remain: the fastest packet kernel), wide-packet (the same without the fall-back: pure
    /// packet occupancy), packet (the binary BVH's packet tracer), a single-ray kernel (single, wide), or auto (hybrid for
    /// packets of 4x4 and more, wide for 2x2 and for single@P, resolved per configuration and named in the report).
    /// The packet kernels count lanes (occupancy).
    #[arg(long, value_name = "single|wide|packet|wide-packet|hybrid|auto", default_value = "hybrid")]
    kernel: Kernel,
    /// Traversal kernel of the single-ray baseline (1x1): wide (the BVH8 one ray at a time, the fastest single-ray
    /// kernel), single (the binary BVH), or any other.
    #[arg(long, value_name = "single|wide|packet|wide-packet|hybrid|auto", default_value = "wide")]
    single_kernel: Kernel,
    /// Clock of the timings: wall, or cpu (the worker threads' CPU time, which leaves out time spent waiting for
    /// a core on a shared machine; on more than one thread it is the total work, not the time to the image).
    #[arg(long, value_name = "wall|cpu", default_value = "wall")]
    clock: BenchClock,
    /// SIMD path of the wide kernel: `auto` takes RAYSTREAM_ISA when set, else the widest this CPU has.
    #[arg(long, value_name = "scalar|sse4.1|avx2|avx512|auto", default_value = "auto", value_parser = super::parse_isa)]
    isa: super::IsaChoice,
    /// Smoke run of seconds: the defaults above become the embedded scene, 32 pixels wide, one repetition (each
    /// can still be given).
    #[arg(long)]
    quick: bool,
    /// Distribution ray tracing instead: the paper's Table 2 (RCS, WRT and DRT), Table 3 (DRT at 4, 16 and 64 spp,
    /// one pixel's samples per packet) and Figure 7 (tests per ray against aperture, light size and glossy
    /// exponent), written as drt-report.md, drt-results.json and fig7_*.svg [scenes default: conference-drt, rtrt
    /// and poolhall from scenes/; width 128, 64 spp, 3 repetitions; with --quick: rtrt and poolhall, 16 pixels
    /// wide, 16 spp, one repetition].
    #[arg(long)]
    drt: bool,
    /// With --drt: the sampler of every render (sobol, stratified or independent), instead of each scene's own;
    /// the report names each scene's sampler.
    #[arg(long, value_name = "sobol|stratified|independent", requires = "drt")]
    sampler: Option<SamplerKind>,
    /// BVH build quality: fast, medium or high (spatial splits); docs/bvh.md measures what each costs and gives.
    #[arg(long, alias = "bvh", value_name = "fast|medium|high", default_value_t = BuildQuality::default(),
          value_parser = super::parse_quality)]
    bvh_quality: BuildQuality,
    /// Benchmark along a camera path instead: the scene file SCENE (a .toml with [[camera.key]] tables, moving
    /// geometry too if it has some) at --path-frames frames spread evenly over its [animation] frames (or its
    /// camera keys' span), every policy and packet size at each frame; writes camera-path.md (per-frame Mrays/s,
    /// the BVH update of each frame, averages over the path) and camera-path.json.
    #[arg(long, value_name = "SCENE", conflicts_with_all = ["drt", "scenes"])]
    camera_path: Option<PathBuf>,
    /// Figure 7's shutter-time sweep instead: the scene file SCENE (a .toml whose geometry moves, e.g.
    /// scenes/motion/poolhall.toml) posed at its first frame with the shutter open for 0 (closed), 1/16, 1/8, 1/4,
    /// 1/2 and 1 frame, ray-type policy against runs in 8x8 packets; writes shutter-sweep.md (box and primitive
    /// tests per ray, Mrays/s and the cost against the closed shutter), shutter-sweep.json and fig7_shutter.svg
    /// [width 128 at the scene's spp, 3 repetitions; with --quick, 32 pixels at 2 spp, one repetition].
    #[arg(long, value_name = "SCENE", conflicts_with_all = ["drt", "scenes", "camera_path"])]
    shutter_sweep: Option<PathBuf>,
    /// A full render against trace-only on its own rays instead (issue 8, §4): for RCS and WRT, the scene file
    /// SCENE (the embedded scene without one) is rendered once recording every batch the traverse stage gets, then
    /// --reps rounds time a render and a trace-only replay of those batches (same rays, kernel --kernel as
    /// resolved for ray-type 8x8 packets, same packets, one thread, outside loading and building); writes
    /// render-vs-trace.md and render-vs-trace.json with both speeds, the share kept (target 0.60) and the
    /// render's Mrays/s against 10 (RCS) and 5 (WRT) [width 1024, 3 repetitions; with --quick, 32 pixels, one].
    #[arg(long, value_name = "SCENE", num_args = 0..=1, conflicts_with_all = ["drt", "scenes", "camera_path", "shutter_sweep"])]
    render_vs_trace: Option<Option<PathBuf>>,
    /// Frames of --camera-path to measure, spread evenly over the path [default: 8; with --quick, 3].
    #[arg(long, value_name = "N", requires = "camera_path", value_parser = super::u32_in_1_to(10_000))]
    path_frames: Option<u32>,
}

/// The distribution scenes of `raystream bench --drt`, in the order of the paper's Table 2.
const DRT_SCENES: [&str; 3] = ["conference-drt", "rtrt", "poolhall"];

/// Runs `raystream bench`.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    // `Error`'s message already ends with its cause; passing it on as a chain would print the cause twice.
    run_inner(args).map_err(|e| anyhow::anyhow!("{e}"))
}

fn run_inner(args: BenchArgs) -> Result<(), Error> {
    if args.drt {
        return run_drt(args);
    }
    if let Some(path) = args.camera_path.clone() {
        return run_camera_path(args, &path);
    }
    if let Some(scene) = args.render_vs_trace.clone() {
        return run_render_vs_trace(args, scene.as_deref());
    }
    if let Some(path) = args.shutter_sweep.clone() {
        return run_shutter_sweep(args, &path);
    }
    // The report folder first: a bad --out should not cost a sweep to discover.
    report::check_folder(&args.out, REPORT_FILES)?;
    let settings = BenchSettings { modes: vec![Mode::Rcs, Mode::Wrt], ..settings(&args)? };
    let mut notes = Vec::new();
    let scenes = match (&args.scenes, args.quick) {
        (Some(dir), _) => load_folder(dir, &mut notes)?,
        (None, false) => load_folder(Path::new("scenes"), &mut notes)?,
        (None, true) => vec![BenchScene { name: "default".into(), scene: default_scene() }],
    };
    let machine = Machine::detect();
    eprintln!(
        "bench on {} ({} cores), commit {}, packets {}, single rays {}, {} clock",
        machine.cpu,
        machine.cores,
        machine.commit,
        settings.kernels.label_for(RenderOptions::default().packet, settings.isa),
        settings.kernels.label_for(PacketShape { width: 1, height: 1 }, settings.isa),
        args.clock.name()
    );
    let ms = bench::run(&scenes, &settings, &mut |line| eprintln!("{line}"))?;
    let files = report::bench::report(&machine, &settings, &notes, &ms);
    for path in report::write_files(&args.out, &files)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The settings of a policy sweep or a camera path from the shared arguments, with no modes: the kernels and
/// SIMD path checked (one this build or CPU lacks is refused before any work), sizes and repetitions defaulted by
/// `--quick`.
fn settings(args: &BenchArgs) -> Result<BenchSettings, Error> {
    let isa = args.isa.arch()?.isa();
    let kernels = BenchKernels { packets: args.kernel, single: args.single_kernel };
    for kernel in [kernels.packets, kernels.single] {
        RenderOptions { kernel, ..Default::default() }.resolved_kernel_checked(&Policy::RayType)?;
    }
    Ok(BenchSettings {
        width: args.width.unwrap_or(if args.quick { 32 } else { 256 }),
        reps: args.reps.unwrap_or(if args.quick { 1 } else { 3 }),
        threads: super::resolve_threads(args.threads),
        packets: PacketShape::SQUARES.to_vec(),
        modes: vec![],
        quick: args.quick,
        bvh_quality: args.bvh_quality,
        kernels,
        isa,
        clock: args.clock,
    })
}

/// `raystream bench --camera-path SCENE`.
fn run_camera_path(args: BenchArgs, path: &Path) -> Result<(), Error> {
    report::check_folder(&args.out, report::path::PATH_REPORT_FILES)?;
    let settings = settings(&args)?;
    let (scene, animation) = raystream::scene::load_animated(path)?;
    let Some(camera) = &animation.camera else {
        return Err(Error::invalid(path, "has no camera path: --camera-path needs [[camera.key]] tables"));
    };
    let (first, last) = animation.frames.unwrap_or_else(|| {
        let (a, b) = camera.span();
        (a.max(0.0).floor() as u32, b.max(0.0).ceil() as u32)
    });
    let frames = bench::path_frames(first, last, args.path_frames.unwrap_or(if args.quick { 3 } else { 8 }));
    let deformations = animation.load_sequences(*frames.first().unwrap_or(&0)..frames.last().map_or(1, |l| l + 1))?;
    let machine = Machine::detect();
    eprintln!("bench --camera-path {} on {} ({} cores), frames {frames:?}", path.display(), machine.cpu, machine.cores);
    let name = path.file_stem().map_or("?".into(), |s| s.to_string_lossy().into_owned());
    let bs = BenchScene { name: name.clone(), scene };
    let results =
        bench::run_camera_path(&bs, &animation, &deformations, &frames, &settings, &mut |l| eprintln!("{l}"))?;
    let files = report::path::path_report(&machine, &settings, &name, &results);
    for path in report::write_files(&args.out, &files)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `raystream bench --render-vs-trace [SCENE]`.
fn run_render_vs_trace(args: BenchArgs, path: Option<&Path>) -> Result<(), Error> {
    use crate::report::replay;
    report::check_folder(&args.out, replay::REPLAY_REPORT_FILES)?;
    let isa = args.isa.arch()?.isa();
    let packet = PacketShape { width: 8, height: 8 };
    let kernel = BenchKernels { packets: args.kernel, single: args.single_kernel }.for_packet(packet.rays());
    RenderOptions { kernel, packet, ..Default::default() }.resolved_kernel_checked(&Policy::RayType)?;
    let scene = match path {
        Some(p) => load_scene(p)?,
        None => default_scene(),
    };
    let width = args.width.unwrap_or(if args.quick { 32 } else { 1024 });
    let reps = args.reps.unwrap_or(if args.quick { 1 } else { 3 });
    let threads = super::resolve_threads(args.threads);
    let load = std::fs::read_to_string("/proc/loadavg").ok().and_then(|s| s.split(' ').next()?.parse().ok());
    let machine = Machine::detect();
    let mut rows = Vec::new();
    let mut size = (width, width);
    for mode in [Mode::Rcs, Mode::Wrt] {
        let mut s = bench::whitted_version(&scene);
        let aspect = s.image.height as f64 / s.image.width.max(1) as f64;
        s.image.width = width;
        s.image.height = ((width as f64 * aspect).round() as u32).max(1);
        size = (s.image.width, s.image.height);
        if mode == Mode::Rcs {
            s.tree.max_depth = 0;
        }
        let mut renderer = raystream::render::Renderer::with_build_quality(&s, args.bvh_quality)?;
        renderer.set_isa(isa)?;
        let options = RenderOptions { threads, kernel, ..RenderOptions::for_plan(renderer.plan(), packet) };
        let c = raystream::replay::compare(&renderer, &Policy::RayType, &options, reps, args.clock)?;
        eprintln!(
            "{}: {} rays, kernel {}, render {:.3} s ({:.2} Mrays/s), trace-only {:.3} s ({:.2} Mrays/s), kept {:.2}",
            mode.name(),
            c.rays,
            c.kernel,
            c.render_seconds,
            c.render_mrays(),
            c.trace_seconds,
            c.trace_mrays(),
            c.kept()
        );
        rows.push((mode, c));
    }
    let setup = replay::ReplaySetup {
        scene: path.map_or("default".to_string(), |p| p.display().to_string()),
        width: size.0,
        height: size.1,
        config: format!("ray-type {packet}"),
        threads,
        reps,
        clock: args.clock.name().to_string(),
        load,
    };
    let files = replay::report(&machine, &setup, &rows);
    for path in report::write_files(&args.out, &files)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `raystream bench --shutter-sweep SCENE`.
fn run_shutter_sweep(args: BenchArgs, path: &Path) -> Result<(), Error> {
    use crate::report::shutter;
    report::check_folder(&args.out, shutter::SHUTTER_REPORT_FILES)?;
    let isa = args.isa.arch()?.isa();
    let kernels = BenchKernels { packets: args.kernel, single: args.single_kernel };
    RenderOptions { kernel: kernels.packets, ..Default::default() }.resolved_kernel_checked(&Policy::RayType)?;
    let (scene, animation) = raystream::scene::load_animated(path)?;
    if !animation.geometry_moves() {
        return Err(Error::invalid(path, "has no moving geometry: --shutter-sweep needs keyed or deforming entries"));
    }
    let frame = animation.frames.map_or(0, |f| f.0);
    let deformations = animation.load_sequences(frame..frame + 1)?;
    let settings = shutter::ShutterSettings {
        width: args.width.unwrap_or(if args.quick { 32 } else { 128 }),
        spp: if args.quick { 2 } else { scene.image.spp },
        reps: args.reps.unwrap_or(if args.quick { 1 } else { 3 }),
        threads: super::resolve_threads(args.threads),
        kernels,
        packet: PacketShape { width: 8, height: 8 },
        clock: args.clock,
        shutters: shutter::SHUTTER_TIMES.to_vec(),
        quick: args.quick,
        isa,
    };
    let machine = Machine::detect();
    eprintln!("bench --shutter-sweep {} on {} ({} cores)", path.display(), machine.cpu, machine.cores);
    let name = path.file_stem().map_or("?".into(), |s| s.to_string_lossy().into_owned());
    let points = shutter::run(&scene, &animation, &deformations, &settings, &mut |l| eprintln!("{l}"))?;
    let files = shutter::report(&machine, &settings, &name, &points);
    for path in report::write_files(&args.out, &files)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `raystream bench --drt`.
fn run_drt(args: BenchArgs) -> Result<(), Error> {
    report::check_folder(&args.out, DRT_REPORT_FILES)?;
    let mut notes = Vec::new();
    let scenes = match &args.scenes {
        Some(dir) => load_folder(dir, &mut notes)?,
        None => {
            let names: &[&str] = if args.quick { &DRT_SCENES[1..] } else { &DRT_SCENES };
            let mut scenes = Vec::new();
            for name in names {
                let path = Path::new("scenes").join(format!("{name}.toml"));
                match load_scene(&path) {
                    Ok(scene) => scenes.push(BenchScene { name: name.to_string(), scene }),
                    Err(e) => {
                        eprintln!("skipping {name}: {e}");
                        notes.push(format!("skipped {name}: {e}"));
                    }
                }
            }
            if scenes.is_empty() {
                return Err(Error::invalid(Path::new("scenes"), "none of the distribution scenes loads"));
            }
            scenes
        }
    };
    let mut settings = DrtSettings::new(args.quick);
    settings.width = args.width.unwrap_or(settings.width);
    settings.reps = args.reps.unwrap_or(settings.reps);
    settings.threads = super::resolve_threads(args.threads);
    settings.kernels = BenchKernels { packets: args.kernel, single: args.single_kernel };
    settings.clock = args.clock;
    settings.sampler = args.sampler;
    let machine = Machine::detect();
    eprintln!(
        "bench --drt on {} ({} cores), commit {}, packets {}, single rays {}, {} clock, sampler {}",
        machine.cpu,
        machine.cores,
        machine.commit,
        settings.kernels.packets,
        settings.kernels.single,
        args.clock.name(),
        args.sampler.map_or("each scene's own", |k| k.key())
    );
    let results = bench::run_drt(&scenes, &settings, &mut |line| eprintln!("{line}"))?;
    let files = report::bench::drt_report(&machine, &settings, &notes, &results);
    for path in report::write_files(&args.out, &files)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Every scene file (`*.toml`) in `dir`, in name order. A scene that does not load is skipped with a line on stderr
/// and a note in the report; a folder that cannot be read, or where no scene loads, is an error (one line, with
/// every scene's reason).
fn load_folder(dir: &Path, notes: &mut Vec<String>) -> Result<Vec<BenchScene>, Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        if path.extension().is_some_and(|e| e == "toml") {
            files.push(path);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(dir, "no scene files (*.toml) in this folder"));
    }
    let (mut scenes, mut skipped) = (Vec::new(), Vec::new());
    for path in &files {
        let name = path.file_stem().map_or("?".into(), |s| s.to_string_lossy().into_owned());
        match load_scene(path) {
            Ok(scene) => scenes.push(BenchScene { name, scene }),
            Err(e) => skipped.push((name, e)),
        }
    }
    if scenes.is_empty() {
        let why: Vec<String> = skipped.iter().map(|(_, e)| e.to_string()).collect();
        let msg = format!("none of its {} scene file(s) loads ({})", files.len(), why.join("; "));
        return Err(Error::invalid(dir, msg));
    }
    for (name, e) in skipped {
        eprintln!("skipping {name}: {e}");
        notes.push(format!("skipped {name}: {e}"));
    }
    Ok(scenes)
}
