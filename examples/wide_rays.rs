//! Times the wide kernels (BVH4, BVH8, every ISA path) against the binary single-ray kernel on ray files of the
//! Embree harness (`../shared/anchors/embree-rays`), one thread, rounds interleaved, and checks that every kernel
//! gives the binary kernel's answers bit for bit.
//!
//! ```text
//! cargo run --release --example wide_rays -- SCENE.obj RAYDIR [--rounds N] [--limit N] [--sets a,b]
//!     [--kernels bvh2,packetN,bvh4,bvh8,bvh4-plain,bvh8-plain,embree,embree-stream] [--isa scalar,sse4.1,avx2,avx512] [--clock wall|cpu]
//!     [--counters on] [--bvh fast|medium|high]
//! ```
//!
//! `RAYDIR` holds `primary.rays`, `reflection.rays`, `diffuse.rays` (closest hit) and `shadow.rays` (any hit).
//! With `--rounds 1 --limit N` it is a fixed workload for `valgrind --tool=callgrind`.

use raystream::bvh::wide::CollapseOptions;
use raystream::bvh::{BuildQuality, Bvh, Bvh4, Bvh8, TraversalCounters};
use raystream::ray::{Hit, Ray, RaySoa};
use raystream::simd::Isa;
use std::path::PathBuf;
use std::time::Instant;

mod common;

use common::{cpu, cpu_time};

enum K<'a> {
    Binary,
    /// The binary packet kernel, packets of this many consecutive rays.
    Packet(usize),
    W4(Bvh4),
    W8(Bvh8),
    #[cfg(feature = "embree")]
    Embree(&'a common::peer::Embree, bool),
    #[cfg(not(feature = "embree"))]
    #[allow(dead_code)] // the lifetime is only used with the Embree peer
    None(std::marker::PhantomData<&'a ()>),
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scene = PathBuf::from(args.next().ok_or("usage: wide_rays SCENE.obj RAYDIR [options]")?);
    let dir = PathBuf::from(args.next().ok_or("usage: wide_rays SCENE.obj RAYDIR [options]")?);
    let (mut rounds, mut limit) = (5usize, usize::MAX);
    let mut use_cpu = false;
    let mut counters = false;
    let mut quality = BuildQuality::default();
    let mut sets: Vec<String> =
        vec!["primary", "reflection", "diffuse", "shadow"].into_iter().map(String::from).collect();
    let mut kernels: Vec<String> = vec!["bvh2".into(), "bvh4".into(), "bvh8".into()];
    let mut isas = Isa::available();
    while let Some(a) = args.next() {
        let v = args.next().ok_or(format!("{a} needs a value"))?;
        match a.as_str() {
            "--rounds" => rounds = v.parse()?,
            "--limit" => limit = v.parse()?,
            "--sets" => sets = v.split(',').map(String::from).collect(),
            "--kernels" => kernels = v.split(',').map(String::from).collect(),
            "--clock" => use_cpu = v == "cpu",
            "--counters" => counters = v == "on",
            "--bvh" => quality = BuildQuality::from_name(&v).ok_or(format!("unknown build quality {v}"))?,
            "--isa" => isas = v.split(',').map(str::parse).collect::<Result<_, _>>()?,
            _ => return Err(format!("unknown option {a}").into()),
        }
    }
    let tris = raystream::scene::load_scene(&scene)?.geometry.triangles();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let bvh = pool.install(|| Bvh::build_with(&tris, quality));
    println!(
        "{}: {} triangles, binary build ({}) {:.3} s",
        scene.display(),
        tris.len(),
        quality.name(),
        bvh.stats().build_time.as_secs_f64()
    );
    #[cfg(feature = "embree")]
    let embree = common::peer::Embree::new(&tris);
    let mut ks: Vec<(String, K)> = Vec::new();
    for k in &kernels {
        match k.as_str() {
            "bvh2" => ks.push(("bvh2".into(), K::Binary)),
            p if p.starts_with("packet") => ks.push((p.into(), K::Packet(p["packet".len()..].parse()?))),
            "bvh4" | "bvh8" | "bvh4-plain" | "bvh8-plain" => {
                let opts = CollapseOptions { merge_leaves: !k.ends_with("-plain") };
                for &isa in &isas {
                    let name = format!("{k}/{isa}");
                    if k.starts_with("bvh4") {
                        let w = Bvh4::from_bvh_with(&bvh, &opts).with_isa(isa)?;
                        if isa == isas[0] {
                            describe(&name, w.stats());
                        }
                        ks.push((name, K::W4(w)));
                    } else {
                        let w = Bvh8::from_bvh_with(&bvh, &opts).with_isa(isa)?;
                        if isa == isas[0] {
                            describe(&name, w.stats());
                        }
                        ks.push((name, K::W8(w)));
                    }
                }
            }
            #[cfg(feature = "embree")]
            "embree" => ks.push(("embree3/single".into(), K::Embree(&embree, false))),
            #[cfg(feature = "embree")]
            "embree-stream" => ks.push(("embree3/stream".into(), K::Embree(&embree, true))),
            _ => return Err(format!("unknown kernel {k}").into()),
        }
    }
    println!("cpu: {}, best ISA {}", cpu(), Isa::best());
    println!(
        "{:<11} {:<20} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "set", "kernel", "median", "min", "max", "med ratio", "max ratio"
    );
    for set in &sets {
        let mut rays = raystream::trace::read_rays(dir.join(format!("{set}.rays")))?;
        rays.truncate(limit);
        let shadow = set == "shadow";
        let reference: Vec<Hit> = rays.iter().map(|r| bvh.intersect(r)).collect();
        let reference_occ: Vec<bool> = rays.iter().map(|r| bvh.occluded(r)).collect();
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); ks.len()];
        let mut hits = vec![Hit::NONE; rays.len()];
        let mut occ = vec![false; rays.len()];
        // Rounds of chunks, every kernel on each chunk in turn: load from other processes hits all kernels alike.
        for _ in 0..rounds {
            let mut round = vec![0.0; ks.len()];
            for start in (0..rays.len()).step_by(CHUNK) {
                let end = (start + CHUNK).min(rays.len());
                for (i, (_, k)) in ks.iter().enumerate() {
                    // Embree's stream layout is made before the clock starts (see `Embree::stage`).
                    #[cfg(feature = "embree")]
                    if let K::Embree(e, true) = k {
                        e.stage(&rays[start..end], shadow);
                    }
                    let (t0, c0) = (Instant::now(), cpu_time());
                    run(k, &bvh, &rays[start..end], shadow, &mut hits[start..end], &mut occ[start..end]);
                    round[i] += if use_cpu { cpu_time() - c0 } else { t0.elapsed().as_secs_f64() };
                }
            }
            for (i, t) in round.into_iter().enumerate() {
                times[i].push(t);
            }
        }
        for (name, k) in &ks {
            run(k, &bvh, &rays, shadow, &mut hits, &mut occ);
            if name.starts_with("embree") {
                let agree = if shadow {
                    occ.iter().zip(&reference_occ).filter(|(a, b)| a == b).count()
                } else {
                    hits.iter().zip(&reference).filter(|(a, b)| a.prim == b.prim).count()
                };
                println!(
                    "{set:<11} {name:<20} agrees with raystream on {:.4}% of rays",
                    100.0 * agree as f64 / n_rays(&rays)
                );
                continue;
            }
            let wrong = if shadow {
                occ.iter().zip(&reference_occ).filter(|(a, b)| a != b).count()
            } else {
                hits.iter().zip(&reference).filter(|(a, b)| (a.t.to_bits(), a.prim) != (b.t.to_bits(), b.prim)).count()
            };
            // NOCHECK=1 lets experiments that are deliberately inexact (to price a step) run to the end.
            if wrong > 0 && std::env::var_os("NOCHECK").is_none() {
                return Err(format!("{set} {name}: {wrong} answers differ from the binary kernel").into());
            }
        }
        for (name, k) in ks.iter().filter(|(n, _)| counters && (n == "bvh2" || n.ends_with(isas[0].name()))) {
            let c = count(k, &bvh, &rays, shadow);
            let n = rays.len() as f64;
            println!(
                "{set:<11} {name:<14} {:>9.1} box tests, {:>6.1} triangle tests per ray",
                c.box_tests as f64 / n,
                c.prim_tests as f64 / n
            );
        }
        let mrays = |t: f64| rays.len() as f64 / t / 1e6;
        let med = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let base = mrays(med(&mut times[0].clone()));
        let base_best = mrays(times[0].iter().copied().fold(f64::INFINITY, f64::min));
        for (i, (name, _)) in ks.iter().enumerate() {
            let m = mrays(med(&mut times[i]));
            let (lo, hi) = (mrays(times[i][times[i].len() - 1]), mrays(times[i][0]));
            println!("{set:<11} {name:<20} {m:>9.2} {lo:>9.2} {hi:>9.2} {:>8.2}x {:>8.2}x", m / base, hi / base_best);
        }
    }
    println!(
        "Mrays/s ({} time) over {rounds} interleaved rounds, one thread;",
        if use_cpu { "thread CPU" } else { "wall" }
    );
    println!(" ratios are to the first kernel listed (of medians, and of the fastest rounds)");
    Ok(())
}

/// Rays per timed slice: small enough to interleave kernels finely, large enough to time reliably.
const CHUNK: usize = 1 << 16;

fn run(k: &K, bvh: &Bvh, rays: &[Ray], shadow: bool, hits: &mut [Hit], occ: &mut [bool]) {
    match (k, shadow) {
        (K::Binary, false) => {
            for (h, r) in hits.iter_mut().zip(rays) {
                *h = bvh.intersect(r);
            }
        }
        (K::Binary, true) => {
            for (o, r) in occ.iter_mut().zip(rays) {
                *o = bvh.occluded(r);
            }
        }
        (&K::Packet(n), _) => {
            let soa = RaySoa::new(rays);
            for start in (0..rays.len()).step_by(n) {
                let end = (start + n).min(rays.len());
                let p = soa.packet(start..end);
                if shadow {
                    bvh.occluded_packet(p, &mut occ[start..end]);
                } else {
                    let (mut t, mut prim) = ([0.0; 256], [0; 256]);
                    bvh.intersect_packet(p, &mut t[..end - start], &mut prim[..end - start]);
                    for (k, h) in hits[start..end].iter_mut().enumerate() {
                        *h = Hit { t: t[k], prim: prim[k] };
                    }
                }
            }
        }
        (K::W4(w), false) => w.intersect_batch(rays, hits),
        (K::W4(w), true) => w.occluded_batch(rays, occ),
        (K::W8(w), false) => w.intersect_batch(rays, hits),
        (K::W8(w), true) => w.occluded_batch(rays, occ),
        #[cfg(feature = "embree")]
        (K::Embree(e, stream), _) => e.run(rays, shadow, *stream, hits, occ),
        #[cfg(not(feature = "embree"))]
        (K::None(_), _) => {}
    }
}

fn count(k: &K, bvh: &Bvh, rays: &[Ray], shadow: bool) -> TraversalCounters {
    let mut c = TraversalCounters::default();
    let mut hits = vec![Hit::NONE; rays.len()];
    let mut occ = vec![false; rays.len()];
    match (k, shadow) {
        (K::Binary, false) => rays.iter().for_each(|r| {
            bvh.intersect_counted(r, &mut c);
        }),
        (K::Binary, true) => rays.iter().for_each(|r| {
            bvh.occluded_counted(r, &mut c);
        }),
        (K::W4(w), false) => w.intersect_batch_counted(rays, &mut hits, &mut c),
        (K::W4(w), true) => w.occluded_batch_counted(rays, &mut occ, &mut c),
        (K::W8(w), false) => w.intersect_batch_counted(rays, &mut hits, &mut c),
        (K::W8(w), true) => w.occluded_batch_counted(rays, &mut occ, &mut c),
        _ => {}
    }
    c
}

fn n_rays(r: &[Ray]) -> f64 {
    r.len().max(1) as f64
}

fn describe(name: &str, s: &raystream::bvh::wide::WideStats) {
    {
        println!(
            "{}: {} nodes ({:.2} children per node), {} leaves, {} blocks ({:.2} triangles per block), depth {}, \
             collapse {:.3} s",
            &name[..4],
            s.nodes,
            s.children as f64 / s.nodes as f64,
            s.leaves,
            s.blocks,
            s.triangles as f64 / s.blocks as f64,
            s.max_depth,
            s.collapse_time.as_secs_f64()
        );
    }
}
