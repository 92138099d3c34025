//! `raystream trace`: trace an externally given ray set through raystream's BVH and write the answers, for
//! comparison with another engine (the Embree harness in `../shared/anchors`) on identical rays.

use anyhow::Context;
use clap::ValueEnum;
use glam::Vec3;
use raystream::bvh::Bvh;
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
}

#[derive(Clone, Copy, ValueEnum)]
enum KernelArg {
    /// One ray at a time.
    Single,
    /// Packets of consecutive rays.
    Packet,
}

/// Loads the scene's triangles in the caller's numbering.
// TODO(scene): use scene::load_scene once it exists, taking its Geometry's triangles.
fn load_triangles(path: &Path) -> Result<Vec<[Vec3; 3]>, Error> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    // tobj starts a new model at every `o`/`g` and at every `usemtl` change, in file order, so concatenating the
    // models keeps OBJ face order. Materials are not needed to trace; a missing MTL is not an error here.
    let (models, _materials) = tobj::load_obj(path, &opts).map_err(|e| match e {
        tobj::LoadError::OpenFileFailed => Error::io(path, std::io::Error::from(std::io::ErrorKind::NotFound)),
        e => Error::invalid(path, e.to_string()),
    })?;
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let vertex = |i: u32| -> Result<Vec3, Error> {
            let i = i as usize;
            p.get(3 * i..3 * i + 3)
                .map(|v| Vec3::new(v[0], v[1], v[2]))
                .ok_or_else(|| Error::invalid(path, format!("model {}: vertex index {i} out of range", m.name)))
        };
        if m.mesh.indices.len() % 3 != 0 {
            return Err(Error::invalid(path, format!("model {}: faces that are not polygons", m.name)));
        }
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push([vertex(f[0])?, vertex(f[1])?, vertex(f[2])?]);
        }
    }
    Ok(tris)
}

/// Runs `raystream trace`.
pub fn run(args: TraceArgs) -> anyhow::Result<()> {
    let kernel = match args.kernel {
        KernelArg::Single => Kernel::Single,
        KernelArg::Packet => Kernel::Packet,
    };
    let threads = if args.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { args.threads };

    let t0 = Instant::now();
    let tris = load_triangles(&args.scene)?;
    let load = t0.elapsed();
    println!("load  {:>9.3} s  {} triangles from {}", load.as_secs_f64(), tris.len(), args.scene.display());

    let bvh = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the thread pool")?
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

    let rays = trace::read_rays(&args.rays)?;
    let t1 = Instant::now();
    let (answered, what) = if args.occluded {
        let occ = trace::trace_occluded(&bvh, &rays, kernel, args.packet, threads)?;
        let n = occ.iter().filter(|&&o| o).count();
        let elapsed = t1.elapsed();
        trace::write_occluded(&args.hits, &occ)?;
        (elapsed, format!("{n} occluded"))
    } else {
        let hits = trace::trace_closest(&bvh, &rays, kernel, args.packet, threads)?;
        let n = hits.iter().filter(|h| h.is_hit()).count();
        let elapsed = t1.elapsed();
        trace::write_hits(&args.hits, &hits)?;
        (elapsed, format!("{n} hits"))
    };
    let kernel_name = match kernel {
        Kernel::Single => "single".to_string(),
        Kernel::Packet => format!("packet {}", args.packet),
    };
    println!(
        "trace {:>9.3} s  {} rays, {what}, {kernel_name}, {threads} threads: {:.2} Mrays/s",
        answered.as_secs_f64(),
        rays.len(),
        rays.len() as f64 / answered.as_secs_f64() / 1e6
    );
    println!("wrote {}", args.hits.display());
    Ok(())
}
