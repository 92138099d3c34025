//! BVH build time and tree quality, per build quality, on one thread and on all: medians of interleaved rounds;
//! then, with `--rays DIR`, what each tree costs the binary kernels on ray files.
//!
//! ```text
//! cargo run --release --example build_quality [--features embree] -- SCENE [--rounds N] [--rays DIR]
//! ```
//!
//! SCENE is a scene file or a bare OBJ. Times are wall clock and, on one thread, the building thread's CPU time
//! (from `/proc/thread-self/schedstat`, which counts only time spent on a CPU, so it stays meaningful on a loaded
//! machine). With `--features embree`, Embree 3's own builds (one thread, medium and high quality) are timed the
//! same way in the same rounds.
//!
//! DIR holds ray files in `raystream trace`'s format named `primary.rays`, `reflection.rays`, `diffuse.rays`
//! (closest hit) and `shadow.rays` (any hit), as `../shared/anchors/embree-rays` writes them; those present are
//! traced on this thread through every tree with the single-ray kernel and packets of 16, the qualities
//! interleaved in each round (thread CPU time, fastest of the rounds), then once with the counted kernels.

use raystream::bvh::{BuildQuality, Bvh, TraversalCounters};
use raystream::ray::{Hit, Ray, RaySoa};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// This thread's CPU time in seconds; `None` where `/proc/thread-self/schedstat` does not exist.
fn cpu_time() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? * 1e-9)
}

/// Wall and thread CPU seconds of `f` run on the current thread.
fn timed<T>(f: impl FnOnce() -> T) -> (f64, f64, T) {
    let (t0, c0) = (Instant::now(), cpu_time());
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (c0, cpu_time()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    (wall, cpu, out)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Timings of one contender over the rounds.
#[derive(Default)]
struct Times {
    wall1: Vec<f64>,
    cpu1: Vec<f64>,
    wall_all: Vec<f64>,
}

/// Embree 3's own build, through the C API of the `embree` crate's `sys` module (the safe wrapper cannot set the
/// build quality or the thread count).
#[cfg(feature = "embree")]
mod embree_build {
    use embree::sys::*;
    use glam::Vec3;

    /// A one-thread Embree device.
    pub struct OneThread(RTCDevice);

    impl OneThread {
        pub fn new() -> OneThread {
            // SAFETY: a NUL-terminated configuration string; the device is released in `drop`.
            OneThread(unsafe { rtcNewDevice(c"threads=1".as_ptr()) })
        }

        /// Builds the scene of `positions` and `indices` at `quality` and releases it; the time covers scene
        /// creation to commit, copying the buffers included, as the Embree harness in `../shared/anchors` times it.
        pub fn build(&self, positions: &[Vec3], indices: &[[u32; 3]], quality: RTCBuildQuality) {
            // SAFETY: the buffers Embree allocates are written within the sizes asked for (3 floats per vertex,
            // 3 indices per triangle); every handle made here is released here.
            unsafe {
                let scene = rtcNewScene(self.0);
                rtcSetSceneBuildQuality(scene, quality);
                let g = rtcNewGeometry(self.0, RTCGeometryType::TRIANGLE);
                let (nv, nt) = (positions.len(), indices.len());
                let v = rtcSetNewGeometryBuffer(g, RTCBufferType::VERTEX, 0, RTCFormat::FLOAT3, 12, nv) as *mut f32;
                let v = std::slice::from_raw_parts_mut(v, 3 * nv);
                for (d, p) in v.chunks_exact_mut(3).zip(positions) {
                    d.copy_from_slice(&p.to_array());
                }
                let i = rtcSetNewGeometryBuffer(g, RTCBufferType::INDEX, 0, RTCFormat::UINT3, 12, nt) as *mut u32;
                let i = std::slice::from_raw_parts_mut(i, 3 * nt);
                for (d, t) in i.chunks_exact_mut(3).zip(indices) {
                    d.copy_from_slice(t);
                }
                rtcCommitGeometry(g);
                rtcAttachGeometry(scene, g);
                rtcReleaseGeometry(g);
                rtcCommitScene(scene);
                rtcReleaseScene(scene);
            }
        }
    }

    impl Drop for OneThread {
        fn drop(&mut self) {
            // SAFETY: the device made in `new`, released once.
            unsafe { rtcReleaseDevice(self.0) }
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut scene = None;
    let mut rounds = 5usize;
    let mut rays_dir = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rounds" => rounds = args.next().ok_or("--rounds needs a number")?.parse()?,
            "--rays" => rays_dir = Some(PathBuf::from(args.next().ok_or("--rays needs a folder")?)),
            _ => scene = Some(PathBuf::from(a)),
        }
    }
    let scene = scene.ok_or("usage: build_quality SCENE [--rounds N]")?;
    let geometry = raystream::scene::load_scene(&scene)?.geometry;
    let tris = geometry.triangles();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let all = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    println!("{}: {} triangles; {rounds} rounds, {threads} threads for 'all'", scene.display(), tris.len());

    let qualities = BuildQuality::ALL;
    let mut times: Vec<Times> = qualities.iter().map(|_| Times::default()).collect();
    let mut stats = vec![None; qualities.len()];
    #[cfg(feature = "embree")]
    let (embree_dev, mut embree_times) = (embree_build::OneThread::new(), [Times::default(), Times::default()]);
    for _ in 0..rounds {
        for (k, &q) in qualities.iter().enumerate() {
            let (wall, cpu, bvh) = one.install(|| timed(|| Bvh::build_with(&tris, q)));
            times[k].wall1.push(wall);
            times[k].cpu1.push(cpu);
            stats[k] = Some(*bvh.stats());
            drop(bvh);
            let (wall, _, bvh) = all.install(|| timed(|| Bvh::build_with(&tris, q)));
            times[k].wall_all.push(wall);
            drop(bvh);
        }
        #[cfg(feature = "embree")]
        for (k, q) in [embree::BuildQuality::MEDIUM, embree::BuildQuality::HIGH].into_iter().enumerate() {
            let (wall, cpu, ()) = timed(|| embree_dev.build(&geometry.positions, &geometry.indices, q));
            embree_times[k].wall1.push(wall);
            embree_times[k].cpu1.push(cpu);
        }
    }
    // Per-round ratios to Embree's high-quality build (thread CPU time), before the medians sort the rounds.
    #[cfg(feature = "embree")]
    let mut to_embree_high: Vec<Vec<f64>> =
        times.iter().map(|t| t.cpu1.iter().zip(&embree_times[1].cpu1).map(|(a, b)| a / b).collect()).collect();
    println!(
        "{:<18} {:>9} {:>9} {:>9} {:>8} {:>8} {:>7} {:>8} {:>8} {:>5}",
        "build", "1t wall", "1t CPU", "all wall", "SAH", "SAH/4", "refs", "nodes", "leaves", "depth"
    );
    for (k, q) in qualities.iter().enumerate() {
        let s = stats[k].ok_or("no rounds")?;
        let t = &mut times[k];
        println!(
            "{:<18} {:>9.3} {:>9.3} {:>9.3} {:>8.2} {:>8.2} {:>7.3} {:>8} {:>8} {:>5}",
            format!("raystream {q}"),
            median(&mut t.wall1),
            median(&mut t.cpu1),
            median(&mut t.wall_all),
            s.sah_cost,
            s.sah_block_cost,
            s.replication(),
            s.nodes,
            s.leaves,
            s.max_depth
        );
    }
    #[cfg(feature = "embree")]
    for (k, name) in ["medium", "high"].into_iter().enumerate() {
        let t = &mut embree_times[k];
        println!("{:<18} {:>9.3} {:>9.3}", format!("Embree 3 {name}"), median(&mut t.wall1), median(&mut t.cpu1));
    }
    #[cfg(feature = "embree")]
    for (k, q) in qualities.iter().enumerate() {
        println!(
            "raystream {q} / Embree 3 high, 1t CPU: {:.3} (median of per-round ratios)",
            median(&mut to_embree_high[k])
        );
    }
    println!("medians of {rounds} interleaved rounds; seconds; SAH costs as defined in raystream::bvh::BuildStats");
    if let Some(dir) = rays_dir {
        let trees: Vec<Bvh> = qualities.iter().map(|&q| Bvh::build_with(&tris, q)).collect();
        one.install(|| trace_sets(&dir, &qualities, &trees, rounds))?;
    }
    Ok(())
}

/// The binary kernels over the ray sets in `dir`, through each tree.
fn trace_sets(dir: &Path, qualities: &[BuildQuality], trees: &[Bvh], rounds: usize) -> Result<(), raystream::Error> {
    const PACKET: usize = 16;
    println!(
        "{:<11} {:<7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "rays", "tree", "single", "ratio", "packet16", "ratio", "box, tri tests per ray (single)"
    );
    for (name, any) in [("primary", false), ("reflection", false), ("diffuse", false), ("shadow", true)] {
        let path = dir.join(format!("{name}.rays"));
        if !path.exists() {
            continue;
        }
        let rays = raystream::trace::read_rays(&path)?;
        let soa = RaySoa::new(&rays);
        let mut best = vec![[f64::INFINITY; 2]; trees.len()];
        for _ in 0..rounds {
            for (k, bvh) in trees.iter().enumerate() {
                let (_, single, ()) = timed(|| trace(bvh, &rays, &soa, 1, any));
                let (_, packet, ()) = timed(|| trace(bvh, &rays, &soa, PACKET, any));
                best[k][0] = best[k][0].min(single);
                best[k][1] = best[k][1].min(packet);
            }
        }
        let n = rays.len() as f64;
        for (k, bvh) in trees.iter().enumerate() {
            let mut c = TraversalCounters::default();
            for r in &rays {
                if any {
                    bvh.occluded_counted(r, &mut c);
                } else {
                    bvh.intersect_counted(r, &mut c);
                }
            }
            println!(
                "{:<11} {:<7} {:>9.2} {:>9.3} {:>9.2} {:>9.3} {:>9.1} {:>9.1}",
                name,
                qualities[k].name(),
                n / best[k][0] / 1e6,
                best[0][0] / best[k][0],
                n / best[k][1] / 1e6,
                best[0][1] / best[k][1],
                c.box_tests as f64 / n,
                c.prim_tests as f64 / n
            );
        }
    }
    println!("Mrays/s, one thread (CPU time, fastest of {rounds}); ratios are speed over the first tree's");
    Ok(())
}

/// Traces every ray of `rays` through `bvh`: one at a time (`packet == 1`) or in packets of `packet`.
fn trace(bvh: &Bvh, rays: &[Ray], soa: &RaySoa, packet: usize, any: bool) {
    if packet == 1 {
        for r in rays {
            if any {
                std::hint::black_box(bvh.occluded(r));
            } else {
                std::hint::black_box(bvh.intersect(r));
            }
        }
        return;
    }
    let (mut t, mut p, mut o) = (vec![0.0; packet], vec![Hit::MISS; packet], vec![false; packet]);
    for s in (0..rays.len()).step_by(packet) {
        let e = (s + packet).min(rays.len());
        let m = e - s;
        if any {
            bvh.occluded_packet(soa.packet(s..e), &mut o[..m]);
        } else {
            bvh.intersect_packet(soa.packet(s..e), &mut t[..m], &mut p[..m]);
        }
        std::hint::black_box((&t, &p, &o));
    }
}
