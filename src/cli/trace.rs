//! `raystream trace`: trace an externally given ray set through raystream's BVH and write the answers, for
//! comparison with another engine (the Embree harness in `../shared/anchors`) on identical rays.
//!
//! The arguments and the output name are checked, and the rays read and checked, before the scene is loaded and
//! its BVH built; the thread pool is started before the timed trace, so the time is the trace's alone.

use raystream::bvh::wide::PacketScratch;
use raystream::bvh::{BuildQuality, Bvh, TraversalCounters};
use raystream::output::check_output_path;
use raystream::ray::{Hit, Ray, RaySoa, MAX_PACKET};
use raystream::trace::{self, Kernel, Workload};
use raystream::Error;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments of `raystream trace`.
#[derive(clap::Args)]
pub struct TraceArgs {
    /// Scene file (.toml) or bare Wavefront OBJ. Triangles are numbered as the hits report them: for an OBJ, in
    /// face order after fan triangulation; for a scene file, its meshes and shapes in file order.
    scene: PathBuf,
    /// Ray file: 8 little-endian f32 per ray, `ox oy oz dx dy dz tnear tfar`. Invalid rays (a NaN or infinite
    /// origin or direction, a zero direction, tnear < 0, tnear > tfar or a NaN end) are counted and answered as
    /// misses (not occluded).
    #[arg(long, value_name = "FILE")]
    rays: PathBuf,
    /// Output: per ray f32 t (+inf on a miss) and u32 triangle index (0xFFFFFFFF on a miss); with --occluded one
    /// byte per ray (1 when occluded). Must not name the ray file or the scene.
    #[arg(long, value_name = "FILE")]
    hits: PathBuf,
    /// Answer occlusion (any hit within [tnear, tfar]) instead of the closest hit.
    #[arg(long)]
    occluded: bool,
    /// Traversal kernel: single (binary BVH, one ray at a time: the reference), wide (BVH8, one ray at a time, a
    /// node's children in one SIMD step), packet (binary BVH packets of --packet rays), wide-packet (BVH8
    /// packets of --packet rays in SIMD lanes), hybrid (wide-packet that goes on ray by ray once few rays remain),
    /// auto (the fastest for the rays: hybrid for packets of at least 16 rays whose directions mostly share their
    /// signs, else wide). The answers are the same with every kernel.
    #[arg(long, value_name = "single|wide|packet|wide-packet|hybrid|auto", default_value = "auto")]
    kernel: Kernel,
    /// SIMD path of the wide kernel: `auto` takes RAYSTREAM_ISA when set, else the widest this CPU has. The
    /// answers are the same on every path.
    #[arg(long, value_name = "scalar|sse4.1|avx2|avx512|auto", default_value = "auto", value_parser = super::parse_isa)]
    isa: super::IsaChoice,
    /// Rays per packet for the packet kernels (consecutive rays of the file), 1 to 256.
    #[arg(long, value_name = "N", default_value_t = trace::DEFAULT_PACKET, value_parser = parse_packet)]
    packet: usize,
    /// Worker threads; 0 uses one per core. At most one per hardware thread: the work is CPU-bound, so more
    /// threads could not run at once and would only add scheduling. A larger number is lowered, with a warning.
    #[arg(long, value_name = "N", default_value_t = 0)]
    threads: usize,
    /// Trace the rays this many times and report the fastest run (the answers are the same every time).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = super::at_least_one::<u32>)]
    repeat: u32,
    /// After the timed run, trace again with the counted kernels and print box and triangle tests per ray.
    #[arg(long)]
    counters: bool,
    /// BVH build quality: fast, medium or high (spatial splits); docs/bvh.md measures what each costs and gives.
    #[arg(long, alias = "bvh", value_name = "fast|medium|high", default_value_t = BuildQuality::default(),
          value_parser = super::parse_quality)]
    bvh_quality: BuildQuality,
}

/// `--packet`: a ray count the packet kernels take.
fn parse_packet(s: &str) -> Result<usize, String> {
    let n: usize = s.trim().parse().map_err(|e| format!("{e}"))?;
    if (1..=MAX_PACKET).contains(&n) {
        Ok(n)
    } else {
        Err(format!("must be 1..={MAX_PACKET}"))
    }
}

/// Runs `raystream trace`.
pub fn run(args: TraceArgs) -> anyhow::Result<()> {
    // A kernel that is not available is refused before any work (`auto` is resolved once the rays are read).
    args.kernel.resolve(Workload::packets(args.packet))?;
    // The SIMD path next: a bad RAYSTREAM_ISA or a path this CPU lacks is an error before any work.
    let arch = args.isa.arch()?;
    // The output first: a name that cannot be written, or that would overwrite an input, costs nothing to refuse.
    check_output_path(&args.hits)?;
    super::refuse_same_file("--hits", &args.hits, &[("--rays", &args.rays), ("the scene", &args.scene)])?;
    // Harmless, but surely the arguments swapped by mistake: a mesh read as rays gives nonsense answers.
    super::refuse_same_file("--rays", &args.rays, &[("the scene", &args.scene)])?;
    // A scene that is not there should not wait for the rays to be read.
    std::fs::metadata(&args.scene).map_err(|e| Error::io(&args.scene, e))?;
    let threads = super::resolve_threads(args.threads);
    let on_threads = super::threads_label(threads);

    // Rays next: a bad ray file should not cost a scene load and build to discover.
    let rays = trace::read_rays(&args.rays)?;
    if rays.is_empty() {
        return Err(Error::invalid(&args.rays, "holds no rays").into());
    }
    let invalid = rays.iter().filter(|r| !trace::is_valid(r)).count();
    say!(
        "read  {} rays from {}{}",
        rays.len(),
        args.rays.display(),
        if invalid > 0 { format!(", {invalid} invalid (answered as misses)") } else { ", all valid".to_string() }
    );

    // `auto` by the ray set (a scan of the directions, outside the timed traces).
    let kernel = trace::resolve_for(args.kernel, &rays, args.packet)?;
    let pool = trace::pool(threads)?;
    let t0 = Instant::now();
    let tris = raystream::scene::load_scene(&args.scene)?.geometry.triangles();
    let load = t0.elapsed();
    say!("load  {:>9.3} s  {} triangles from {}", load.as_secs_f64(), tris.len(), args.scene.display());

    let mut bvh = pool.install(|| Bvh::build_with(&tris, args.bvh_quality));
    bvh.set_isa(arch.isa())?;
    let s = bvh.stats();
    say!(
        "build {:>9.3} s  {}: {} nodes, {} leaves, depth {}, SAH cost {:.2}, {:.3} references per triangle, {} \
         degenerate triangles left out ({on_threads})",
        s.build_time.as_secs_f64(),
        s.quality,
        s.nodes,
        s.leaves,
        s.max_depth,
        s.sah_cost,
        s.replication(),
        s.degenerate
    );

    // Every BVH8 kernel collapses the tree here, before the timed traces (it is collapsed on first use).
    if kernel.uses_wide_tree() {
        let w = bvh.wide().stats();
        say!(
            "wide  {:>9.3} s  BVH{}: {} nodes ({:.1} children each), {} leaves in {} blocks of 4 ({:.2} triangles \
             each), depth {}; SIMD path {}",
            w.collapse_time.as_secs_f64(),
            w.width,
            w.nodes,
            w.children as f64 / w.nodes.max(1) as f64,
            w.leaves,
            w.blocks,
            w.triangles as f64 / w.blocks.max(1) as f64,
            w.max_depth,
            bvh.isa()
        );
    }
    // Only the traces are timed: the pool is already running, the wide tree (if used) collapsed, and the answers
    // are written afterwards.
    let (what, fastest) = if args.occluded {
        let (occ, fastest) =
            fastest_of(args.repeat, &pool, || trace::trace_occluded_in(&pool, &bvh, &rays, kernel, args.packet))?;
        trace::write_occluded(&args.hits, &occ)?;
        (format!("{} occluded", occ.iter().filter(|&&o| o).count()), fastest)
    } else {
        let (hits, fastest) =
            fastest_of(args.repeat, &pool, || trace::trace_closest_in(&pool, &bvh, &rays, kernel, args.packet))?;
        trace::write_hits(&args.hits, &hits)?;
        (format!("{} hits", hits.iter().filter(|h| h.is_hit()).count()), fastest)
    };
    let kernel_name = match kernel {
        Kernel::Packet => format!("kernel packet {}", args.packet),
        Kernel::WidePacket | Kernel::Hybrid => {
            let o = trace::packet_options(&bvh, kernel);
            format!(
                "kernel {kernel}/{} {} (BVH8, {} rays per vector, single at {})",
                bvh.isa(),
                args.packet,
                o.width,
                o.single_at
            )
        }
        Kernel::Wide => format!("kernel wide/{} (BVH8)", bvh.isa()),
        k => format!("kernel {k}"),
    };
    say!(
        "trace {:>9.3} s  {}{} rays, {what}, {kernel_name}, {on_threads}{}: {:.2} Mrays/s",
        fastest.wall.as_secs_f64(),
        fastest.cpu.map_or(String::new(), |c| format!("(cpu {:.3} s)  ", c.as_secs_f64())),
        rays.len(),
        if args.repeat > 1 { format!(", fastest of {}", args.repeat) } else { String::new() },
        rays.len() as f64 / fastest.wall.as_secs_f64().max(1e-9) / 1e6
    );
    say!("wrote {}", args.hits.display());
    if args.counters {
        let c = count(&bvh, &rays, kernel, args.packet, args.occluded);
        let n = rays.len() as f64;
        say!(
            "work  {:.1} box tests, {:.1} triangle tests per ray; {:.1} packet node visits per packet",
            c.box_tests as f64 / n,
            c.prim_tests as f64 / n,
            c.packet_nodes as f64 / (n / args.packet as f64)
        );
    }
    Ok(())
}

/// The wall-clock time of a trace and the CPU time of the pool's threads during it (`None` where the system
/// does not tell).
#[derive(Clone, Copy)]
struct Timing {
    wall: Duration,
    cpu: Option<Duration>,
}

/// Runs `trace` `repeat` times (at least once) on `pool`'s threads; returns the last answers and the timing of the
/// fastest run (by the wall clock).
fn fastest_of<T>(
    repeat: u32,
    pool: &rayon::ThreadPool,
    mut trace: impl FnMut() -> raystream::Result<T>,
) -> raystream::Result<(T, Timing)> {
    let mut timed = || {
        let cpu = raystream::cputime::pool_threads(pool);
        let start = Instant::now();
        let answers = trace()?;
        let wall = start.elapsed();
        Ok::<_, raystream::Error>((
            answers,
            Timing { wall, cpu: raystream::cputime::since(cpu, raystream::cputime::pool_threads(pool)) },
        ))
    };
    let (mut answers, mut fastest) = timed()?;
    for _ in 1..repeat {
        let (a, t) = timed()?;
        answers = a;
        if t.wall < fastest.wall {
            fastest = t;
        }
    }
    Ok((answers, fastest))
}

/// Traces `rays` again, on this thread, with the counted kernels.
fn count(bvh: &Bvh, rays: &[Ray], kernel: Kernel, packet: usize, occluded: bool) -> TraversalCounters {
    let mut c = TraversalCounters::default();
    match kernel {
        // `kernel` is resolved: never `Auto`.
        Kernel::Single | Kernel::Auto => {
            for r in rays {
                if occluded {
                    bvh.occluded_counted(r, &mut c);
                } else {
                    bvh.intersect_counted(r, &mut c);
                }
            }
        }
        Kernel::Wide => {
            if occluded {
                bvh.wide().occluded_batch_counted(rays, &mut vec![false; rays.len()], &mut c);
            } else {
                bvh.wide().intersect_batch_counted(rays, &mut vec![Hit::NONE; rays.len()], &mut c);
            }
        }
        Kernel::WidePacket | Kernel::Hybrid => {
            let soa = RaySoa::new(rays);
            let (all, opts) = (soa.packet(0..rays.len()), trace::packet_options(bvh, kernel));
            let mut scratch = PacketScratch::default();
            if occluded {
                bvh.wide().occluded_packets(
                    all,
                    packet,
                    &mut vec![false; rays.len()],
                    opts,
                    &mut scratch,
                    Some(&mut c),
                );
            } else {
                let (mut t, mut prim) = (vec![0.0; rays.len()], vec![0; rays.len()]);
                bvh.wide().intersect_packets(all, packet, &mut t, &mut prim, opts, &mut scratch, Some(&mut c));
            }
        }
        Kernel::Packet => {
            for p in rays.chunks(packet.clamp(1, MAX_PACKET)) {
                let soa = RaySoa::new(p);
                let pr = soa.packet(0..p.len());
                if occluded {
                    bvh.occluded_packet_counted(pr, &mut vec![false; p.len()], &mut c);
                } else {
                    bvh.intersect_packet_counted(pr, &mut vec![0.0; p.len()], &mut vec![0; p.len()], &mut c);
                }
            }
        }
    }
    c
}
