//! `raystream trace`: trace an externally given ray set through raystream's BVH and write the answers, for
//! comparison with another engine (the Embree harness in `../shared/anchors`) on identical rays.

use clap::ValueEnum;
use glam::Vec3;
use raystream::bvh::{Bvh, TraversalCounters};
use raystream::ray::{Ray, RaySoa, MAX_PACKET};
use raystream::trace::{self, Kernel};
use raystream::Error;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `raystream trace`.
#[derive(clap::Args)]
pub struct TraceArgs {
    /// The scene: a Wavefront OBJ (triangles numbered in face order after fan triangulation).
    scene: PathBuf,
    /// Ray file: 8 little-endian f32 per ray, `ox oy oz dx dy dz tnear tfar`.
    #[arg(long)]
    rays: PathBuf,
    /// Output: per ray f32 t (+inf on a miss) and u32 triangle index; with --occluded one byte per ray.
    #[arg(long)]
    hits: PathBuf,
    /// Answer occlusion (any hit within [tnear, tfar]) instead of the closest hit.
    #[arg(long)]
    occluded: bool,
    /// Traversal kernel.
    #[arg(long, value_enum, default_value_t = KernelArg::Single)]
    kernel: KernelArg,
    /// Rays per packet for the packet kernel (consecutive rays of the file), 1 to 256.
    #[arg(long, default_value_t = trace::DEFAULT_PACKET)]
    packet: usize,
    /// Worker threads; 0 uses one per core.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Trace the rays this many times and report the fastest run (the answers are the same every time).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    repeat: u32,
    /// After the timed run, trace again with the counted kernels and print box and triangle tests per ray.
    #[arg(long)]
    counters: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum KernelArg {
    /// One ray at a time.
    Single,
    /// Packets of consecutive rays.
    Packet,
}

/// Loads the scene's triangles in the caller's numbering: for a bare OBJ, OBJ face order after fan
/// triangulation; for a scene file, its meshes and shapes in file order.
fn load_triangles(path: &Path) -> Result<Vec<[Vec3; 3]>, Error> {
    Ok(raystream::scene::load_scene(path)?.geometry.triangles())
}

/// Runs `raystream trace`.
pub fn run(args: TraceArgs) -> anyhow::Result<()> {
    // `Error`'s message already ends with its cause; passing it on as a chain would print the cause twice.
    run_inner(args).map_err(|e| anyhow::anyhow!("{e}"))
}

fn run_inner(args: TraceArgs) -> Result<(), Error> {
    let kernel = match args.kernel {
        KernelArg::Single => Kernel::Single,
        KernelArg::Packet => Kernel::Packet,
    };
    let threads = super::resolve_threads(args.threads);

    // Rays first: a bad ray file should not cost a scene load and build to discover.
    let rays = trace::read_rays(&args.rays)?;
    let t0 = Instant::now();
    let tris = load_triangles(&args.scene)?;
    let load = t0.elapsed();
    println!("load  {:>9.3} s  {} triangles from {}", load.as_secs_f64(), tris.len(), args.scene.display());

    let bvh = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Setting(format!("cannot start {threads} threads: {e}")))?
        .install(|| Bvh::build(&tris));
    let s = bvh.stats();
    println!(
        "build {:>9.3} s  {} nodes, {} leaves, depth {}, {} degenerate triangles left out ({threads} threads)",
        s.build_time.as_secs_f64(),
        s.nodes,
        s.leaves,
        s.max_depth,
        s.degenerate
    );

    let mut answered = std::time::Duration::MAX;
    let what = if args.occluded {
        let mut occ = Vec::new();
        for _ in 0..args.repeat {
            let t1 = Instant::now();
            occ = trace::trace_occluded(&bvh, &rays, kernel, args.packet, threads)?;
            answered = answered.min(t1.elapsed());
        }
        trace::write_occluded(&args.hits, &occ)?;
        format!("{} occluded", occ.iter().filter(|&&o| o).count())
    } else {
        let mut hits = Vec::new();
        for _ in 0..args.repeat {
            let t1 = Instant::now();
            hits = trace::trace_closest(&bvh, &rays, kernel, args.packet, threads)?;
            answered = answered.min(t1.elapsed());
        }
        trace::write_hits(&args.hits, &hits)?;
        format!("{} hits", hits.iter().filter(|h| h.is_hit()).count())
    };
    let kernel_name = match kernel {
        Kernel::Single => "single".to_string(),
        Kernel::Packet => format!("packet {}", args.packet),
    };
    println!(
        "trace {:>9.3} s  {} rays, {what}, {kernel_name}, {threads} threads{}: {:.2} Mrays/s",
        answered.as_secs_f64(),
        rays.len(),
        if args.repeat > 1 { format!(", fastest of {}", args.repeat) } else { String::new() },
        rays.len() as f64 / answered.as_secs_f64() / 1e6
    );
    println!("wrote {}", args.hits.display());
    if args.counters {
        let c = count(&bvh, &rays, kernel, args.packet, args.occluded);
        let n = rays.len().max(1) as f64;
        println!(
            "work  {:.1} box tests, {:.1} triangle tests per ray; {:.1} packet node visits per packet",
            c.box_tests as f64 / n,
            c.prim_tests as f64 / n,
            c.packet_nodes as f64 / (n / args.packet as f64)
        );
    }
    Ok(())
}

/// Traces `rays` again, on this thread, with the counted kernels.
fn count(bvh: &Bvh, rays: &[Ray], kernel: Kernel, packet: usize, occluded: bool) -> TraversalCounters {
    let mut c = TraversalCounters::default();
    match kernel {
        Kernel::Single => {
            for r in rays {
                if occluded {
                    bvh.occluded_counted(r, &mut c);
                } else {
                    bvh.intersect_counted(r, &mut c);
                }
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
