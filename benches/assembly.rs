//! Assembly policies on one batch of secondary rays: cutting the batch into packets alone, and cutting plus
//! tracing the packets, per policy and packet size. On the embedded scene, and on the conference room when
//! `../shared` is present.
//!
//! The batch imitates a bounce of reflection rays: 1024 rays in runs of eight (as from one material run of a
//! packet) whose directions are close within a run and random across runs. Each iteration refills the stream from
//! the same records first (assembly reorders it), a cost every policy pays alike.

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::Vec3;
use raystream::bvh::{Bvh, TriangleTest};
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::rng::Pcg32;
use raystream::stats::BounceStats;
use raystream::stream::{HitStream, MediumStack, RayRecord, RayStream, RayType};
use raystream::traverse::{Kernel, Traversal};
use std::hint::black_box;
use std::path::Path;

const BATCH: usize = 1024;

fn batch(scene: &raystream::scene::Scene) -> Vec<RayRecord> {
    let (lo, hi) =
        scene.geometry.triangles().iter().flatten().fold((Vec3::MAX, Vec3::MIN), |(a, b), &p| (a.min(p), b.max(p)));
    let (center, extent) = ((lo + hi) * 0.5, (hi - lo) * 0.25);
    let mut rng = Pcg32::new(1);
    let mut records = Vec::with_capacity(BATCH);
    for run in 0..BATCH / 8 {
        let base = rng.direction();
        let origin = center + extent * (rng.direction() * rng.next_f32());
        for _ in 0..8 {
            records.push(RayRecord {
                origin: origin + extent * 0.02 * rng.direction(),
                direction: (base + 0.05 * rng.direction()).normalize_or(base),
                tnear: 0.0,
                tfar: f32::INFINITY,
                weight: Vec3::ONE,
                pixel: run as u32,
                sample: 0,
                depth: 1,
                kind: RayType::Reflection,
                medium: MediumStack::VACUUM,
                run: run as u32,
                key: raystream::stream::PathKey::ROOT,
                lobe_pdf: 0.0,
                time: 0.0,
            });
        }
    }
    // Interleave runs, as rays of many packets meet in one queue.
    let mut shuffled = Vec::with_capacity(BATCH);
    for i in 0..8 {
        shuffled.extend(records.iter().skip(i).step_by(8).copied());
    }
    shuffled
}

fn bench_scene(c: &mut Criterion, name: &str, scene: &raystream::scene::Scene) {
    let bvh = Bvh::build(&scene.geometry.triangles());
    let records = batch(scene);
    let arena = Bump::new();
    let mut rays = RayStream::with_capacity_in(BATCH, &arena);
    let mut packets = BVec::with_capacity_in(BATCH, &arena);
    let mut hits = HitStream::with_capacity_in(BATCH, &arena);
    let mut group = c.benchmark_group(format!("assembly/{name}"));
    group.throughput(Throughput::Elements(BATCH as u64));
    for size in [4usize, 16, 64, 256] {
        for policy in Policy::ALL {
            let id = format!("{}/{size}", policy.name());
            group.bench_function(BenchmarkId::new("assemble", &id), |b| {
                b.iter(|| {
                    rays.clear();
                    records.iter().for_each(|r| rays.push(*r));
                    packets.clear();
                    policy.assemble(&mut rays, size, &mut packets);
                    black_box(packets.len())
                })
            });
            group.bench_function(BenchmarkId::new("assemble+trace", &id), |b| {
                b.iter(|| {
                    rays.clear();
                    records.iter().for_each(|r| rays.push(*r));
                    packets.clear();
                    policy.assemble(&mut rays, size, &mut packets);
                    let mut stats = BounceStats::default();
                    raystream::traverse::closest::<false>(
                        &bvh,
                        Traversal { kernel: Kernel::Packet, tests: TriangleTest::Watertight.into() },
                        &rays,
                        &packets,
                        &mut hits,
                        &mut stats,
                    );
                    black_box(stats.hits)
                })
            });
        }
    }
    group.finish();
}

fn assembly(c: &mut Criterion) {
    bench_scene(c, "default", &raystream::scene::default_scene());
    let conference = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/conference.toml");
    match raystream::scene::load_scene(&conference) {
        Ok(scene) => bench_scene(c, "conference", &scene),
        Err(e) => eprintln!("skipping the conference room (needs ../shared/scenes/conference): {e}"),
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = assembly
}
criterion_main!(benches);
