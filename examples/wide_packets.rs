//! Times the SIMD packet kernels and the hybrid of the BVH8 (packet sizes 2x2 to 16x16, lane widths, hybrid
//! thresholds) against the single-ray BVH8 kernel, Embree 3's single-ray and stream modes with `--features
//! embree` and obvhs's CWBVH with `--features obvhs`, on ray files of the Embree harness, one thread, rounds
//! interleaved; checks every answer against the single-ray kernel. Embree's stream modes get their rays laid out in
//! their own layout before the clock starts, as the packet kernels get their SoA columns.
//!
//! ```text
//! cargo run --release --example wide_packets [--features embree,obvhs] -- SCENE.obj RAYDIR [--rounds N]
//!     [--sets primary,reflection,diffuse,shadow] [--sizes 4,16,64,256] [--widths 4,8,16]
//!     [--single-at 0,4] [--counters on] [--clock wall|cpu] [--check off]
//! ```
//!
//! `--check off` skips the check (and its extra pass of every packet kernel over the whole set), so that under
//! `valgrind --tool=callgrind --toggle-collect=*intersect_packets*` with `--rounds 1` and one packet kernel the
//! count is that kernel's, one pass over the set (docs/kernels.md, "Common-origin packets").
//!
//! The harness writes a 1024x768 view's rays in 4x4 pixel tiles (secondary sets one per primary hit, in the same
//! order). When a set has exactly 1024x768 rays it is reordered so that every run of 4, 16, 64 and 256 rays is a
//! 2x2, 4x4, 8x8 or 16x16 square of pixels (Morton order within 16x16 blocks), which is what a renderer's packets
//! of those sizes hold; other files are traced in file order.

use raystream::bvh::wide::{PacketOptions, PacketScratch, PacketWidth};
use raystream::bvh::{Bvh, Bvh8, TraversalCounters};
use raystream::ray::{Hit, Ray, RaySoa};
use raystream::simd::Isa;
use std::path::PathBuf;
use std::time::Instant;

mod common;

use common::{cpu, cpu_time};

#[derive(Clone, Copy)]
enum K {
    Wide,
    Packet(usize, PacketOptions),
    /// Embree 3's stream mode (`true`) or its single-ray mode (`false`), so that a packet kernel is set against
    /// Embree's best mode on the same rays in the same order.
    #[cfg(feature = "embree")]
    Embree(bool),
    /// obvhs's CWBVH, one ray at a time.
    #[cfg(feature = "obvhs")]
    Obvhs,
}

fn list<T: std::str::FromStr>(v: &str) -> Result<Vec<T>, String> {
    v.split(',').map(|x| x.parse::<T>().map_err(|_| format!("bad value '{x}'"))).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let usage = "usage: wide_packets SCENE.obj RAYDIR [options]";
    let mut args = std::env::args().skip(1);
    let scene = PathBuf::from(args.next().ok_or(usage)?);
    let dir = PathBuf::from(args.next().ok_or(usage)?);
    let mut rounds = 5usize;
    let mut sets: Vec<String> = ["primary", "reflection", "diffuse", "shadow"].map(String::from).to_vec();
    let mut sizes = vec![4usize, 16, 64, 256];
    let mut widths = vec![PacketWidth::for_isa(Isa::best())];
    let mut single_at = vec![0u32, raystream::bvh::wide::HYBRID_SINGLE_AT];
    let (mut counters, mut use_cpu, mut check) = (false, false, true);
    while let Some(a) = args.next() {
        let v = args.next().ok_or(format!("{a} needs a value"))?;
        match a.as_str() {
            "--rounds" => rounds = v.parse()?,
            "--sets" => sets = list(&v)?,
            "--sizes" => sizes = list(&v)?,
            "--widths" => widths = list(&v)?,
            "--single-at" => single_at = list(&v)?,
            "--counters" => counters = v == "on",
            "--clock" => use_cpu = v == "cpu",
            "--check" => check = v != "off",
            _ => return Err(format!("unknown option {a}").into()),
        }
    }
    let tris = raystream::scene::load_scene(&scene)?.geometry.triangles();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let bvh = pool.install(|| Bvh::build(&tris));
    let tree = Bvh8::from_bvh(&bvh);
    println!("{}: {} triangles; cpu {}; ISA {}", scene.display(), tris.len(), cpu(), tree.isa());
    #[cfg(feature = "embree")]
    let embree = common::peer::Embree::new(&tris);
    #[cfg(feature = "obvhs")]
    let obvhs = common::obvhs_peer::Obvhs::new(&tris);
    let mut ks: Vec<(String, K)> = vec![("wide (single ray)".into(), K::Wide)];
    for &size in &sizes {
        for &width in &widths {
            for &s in &single_at {
                let name = match s {
                    0 => format!("packet {size} w{width}"),
                    _ => format!("hybrid {size} w{width} at {s}"),
                };
                ks.push((name, K::Packet(size, PacketOptions { width, single_at: s })));
            }
        }
    }
    #[cfg(feature = "embree")]
    ks.push(("embree3 single".into(), K::Embree(false)));
    #[cfg(feature = "embree")]
    ks.push(("embree3 stream".into(), K::Embree(true)));
    #[cfg(feature = "obvhs")]
    ks.push(("obvhs cwbvh".into(), K::Obvhs));
    println!("{:<11} {:<26} {:>9} {:>9} {:>9} {:>9}", "set", "kernel", "median", "min", "max", "vs wide");
    for set in &sets {
        let rays = tiled(raystream::trace::read_rays(dir.join(format!("{set}.rays")))?);
        let shadow = set == "shadow";
        let soa = RaySoa::new(&rays);
        let mut want = vec![Hit::NONE; rays.len()];
        let mut want_occ = vec![false; rays.len()];
        tree.intersect_batch(&rays, &mut want);
        tree.occluded_batch(&rays, &mut want_occ);
        let mut scratch = PacketScratch::default();
        let (mut t, mut prim, mut occ) = (vec![0.0; rays.len()], vec![0; rays.len()], vec![false; rays.len()]);
        let mut hits = vec![Hit::NONE; rays.len()];
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); ks.len()];
        for _ in 0..rounds {
            let mut round = vec![0.0; ks.len()];
            for start in (0..rays.len()).step_by(CHUNK) {
                let end = (start + CHUNK).min(rays.len());
                for (i, (_, k)) in ks.iter().enumerate() {
                    #[cfg(feature = "embree")]
                    if let K::Embree(true) = *k {
                        embree.stage(&rays[start..end], shadow);
                    }
                    let (t0, c0) = (Instant::now(), cpu_time());
                    let out = Out {
                        hits: &mut hits[start..end],
                        t: &mut t[start..end],
                        prim: &mut prim[start..end],
                        occ: &mut occ[start..end],
                    };
                    run(*k, &tree, &rays[start..end], &soa, start..end, shadow, out, &mut scratch, None);
                    #[cfg(feature = "embree")]
                    if let K::Embree(stream) = *k {
                        embree.run(&rays[start..end], shadow, stream, &mut hits[start..end], &mut occ[start..end]);
                    }
                    #[cfg(feature = "obvhs")]
                    if let K::Obvhs = *k {
                        obvhs.run(&rays[start..end], shadow, &mut hits[start..end], &mut occ[start..end]);
                    }
                    round[i] += if use_cpu { cpu_time() - c0 } else { t0.elapsed().as_secs_f64() };
                }
            }
            for (i, r) in round.into_iter().enumerate() {
                times[i].push(r);
            }
        }
        // The peers' share of answers that agree with raystream's (their triangle tests are not raystream's, so
        // a few rays on edges differ): a peer that misses the scene would look fast.
        let mut agree: Vec<Option<f64>> = vec![None; ks.len()];
        for (i, (name, k)) in ks.iter().enumerate() {
            let peer = !matches!(k, K::Wide | K::Packet(..));
            if peer {
                #[cfg(feature = "embree")]
                if let K::Embree(stream) = *k {
                    embree.run(&rays, shadow, stream, &mut hits, &mut occ);
                }
                #[cfg(feature = "obvhs")]
                if let K::Obvhs = *k {
                    obvhs.run(&rays, shadow, &mut hits, &mut occ);
                }
                let same = if shadow {
                    occ.iter().zip(&want_occ).filter(|(a, b)| a == b).count()
                } else {
                    hits.iter().zip(&want).filter(|(a, b)| a.prim == b.prim).count()
                };
                agree[i] = Some(same as f64 / rays.len().max(1) as f64);
            }
            if check && matches!(k, K::Packet(..)) {
                let out = Out { hits: &mut hits, t: &mut t, prim: &mut prim, occ: &mut occ };
                run(*k, &tree, &rays, &soa, 0..rays.len(), shadow, out, &mut scratch, None);
                let wrong = if shadow {
                    occ.iter().zip(&want_occ).filter(|(a, b)| a != b).count()
                } else {
                    (0..rays.len())
                        .filter(|&i| (t[i].to_bits(), prim[i]) != (want[i].t.to_bits(), want[i].prim))
                        .count()
                };
                if wrong > 0 {
                    return Err(format!("{set} {name}: {wrong} answers differ from the single-ray kernel").into());
                }
            }
        }
        let mrays = |s: f64| rays.len() as f64 / s / 1e6;
        let med = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let base = mrays(med(&times[0]));
        for (i, (name, k)) in ks.iter().enumerate() {
            let m = mrays(med(&times[i]));
            let (lo, hi) = (
                mrays(times[i].iter().copied().fold(0.0, f64::max)),
                mrays(times[i].iter().copied().fold(f64::INFINITY, f64::min)),
            );
            print!("{set:<11} {name:<26} {m:>9.2} {lo:>9.2} {hi:>9.2} {:>8.2}x", m / base);
            if let Some(a) = agree[i] {
                print!("  agrees with raystream on {:.3}% of rays", 100.0 * a);
            }
            if counters && !matches!(k, K::Packet(..)) {
                println!();
                continue;
            }
            if counters {
                let mut c = TraversalCounters::default();
                let out = Out { hits: &mut hits, t: &mut t, prim: &mut prim, occ: &mut occ };
                run(*k, &tree, &rays, &soa, 0..rays.len(), shadow, out, &mut scratch, Some(&mut c));
                let n = rays.len() as f64;
                let K::Packet(size, _) = k else { unreachable!() };
                let visits = c.packet_nodes.max(1) as f64;
                print!(
                    "  {:>6.1} box {:>6.1} tri per ray; {:>6.1} rays per packet visit ({:>5.1}% of {size})",
                    c.box_tests as f64 / n,
                    c.prim_tests as f64 / n,
                    c.active_lanes as f64 / visits,
                    100.0 * c.active_lanes as f64 / (visits * *size as f64)
                );
            }
            println!();
        }
    }
    println!(
        "Mrays/s ({} time), medians over {rounds} interleaved rounds, one thread",
        if use_cpu { "thread CPU" } else { "wall" }
    );
    Ok(())
}

/// Rays per timed slice, a multiple of every packet size.
const CHUNK: usize = 1 << 16;

struct Out<'a> {
    hits: &'a mut [Hit],
    t: &'a mut [f32],
    prim: &'a mut [u32],
    occ: &'a mut [bool],
}

#[allow(clippy::too_many_arguments)] // An example's one dispatch point.
fn run(
    k: K,
    tree: &Bvh8,
    rays: &[Ray],
    soa: &RaySoa,
    range: std::ops::Range<usize>,
    shadow: bool,
    out: Out,
    scratch: &mut PacketScratch,
    counters: Option<&mut TraversalCounters>,
) {
    match k {
        K::Wide if shadow => tree.occluded_batch(rays, out.occ),
        K::Wide => tree.intersect_batch(rays, out.hits),
        K::Packet(size, opts) if shadow => {
            tree.occluded_packets(soa.packet(range), size, out.occ, opts, scratch, counters)
        }
        K::Packet(size, opts) => {
            tree.intersect_packets(soa.packet(range), size, out.t, out.prim, opts, scratch, counters)
        }
        #[cfg(feature = "embree")]
        K::Embree(_) => {}
        #[cfg(feature = "obvhs")]
        K::Obvhs => {}
    }
}

/// The harness's 4x4-tile order of a 1024x768 view reordered to Morton order within 16x16 blocks (see the module
/// docs); other ray counts unchanged.
fn tiled(rays: Vec<Ray>) -> Vec<Ray> {
    const W: usize = 1024;
    const H: usize = 768;
    if rays.len() != W * H {
        println!("({} rays: not a 1024x768 view, traced in file order)", rays.len());
        return rays;
    }
    let morton = |x: usize, y: usize| (0..4).fold(0, |m, b| m | (x >> b & 1) << (2 * b) | (y >> b & 1) << (2 * b + 1));
    let mut out = vec![rays[0]; rays.len()];
    for y in 0..H {
        for x in 0..W {
            let old = ((y / 4) * (W / 4) + x / 4) * 16 + (y % 4) * 4 + x % 4;
            let new = ((y / 16) * (W / 16) + x / 16) * 256 + morton(x % 16, y % 16);
            out[new] = rays[old];
        }
    }
    out
}
