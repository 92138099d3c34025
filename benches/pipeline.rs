//! The whole pipeline (generate, traverse, shade, spawn, queues): a small frame per policy and packet size, single
//! threaded, in rays per second, for RCS (max depth 0) and WRT. On the embedded scene, and on the conference room
//! when `../shared` is present.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use raystream::generate::PacketShape;
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::render::{RenderOptions, Renderer};
use std::hint::black_box;
use std::path::Path;

fn bench_scene(c: &mut Criterion, name: &str, mut scene: raystream::scene::Scene) {
    let aspect = scene.image.height as f32 / scene.image.width as f32;
    scene.image.width = 128;
    scene.image.height = (128.0 * aspect) as u32;
    for (mode, depth) in [("RCS", Some(0)), ("WRT", None)] {
        let mut s = scene.clone();
        if let Some(d) = depth {
            s.tree.max_depth = d;
        }
        let renderer = Renderer::new(&s).expect("the scene renders");
        let mut group = c.benchmark_group(format!("pipeline/{name}/{mode}"));
        for packet in PacketShape::SQUARES {
            for policy in Policy::ALL {
                if packet.rays() == 1 && policy != Policy::Single {
                    continue; // at 1x1 every policy traces single rays
                }
                let options = RenderOptions { packet, threads: 1, ..RenderOptions::default() };
                let rays = renderer.render(&policy, &options).expect("renders").stats.total_rays();
                group.throughput(Throughput::Elements(rays));
                group.bench_function(BenchmarkId::new(policy.name(), packet), |b| {
                    b.iter(|| black_box(renderer.render(&policy, &options).expect("renders").stats.total_rays()))
                });
            }
        }
        group.finish();
    }
}

fn pipeline(c: &mut Criterion) {
    bench_scene(c, "default", raystream::scene::default_scene());
    let conference = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/conference.toml");
    match raystream::scene::load_scene(&conference) {
        Ok(scene) => bench_scene(c, "conference", scene),
        Err(e) => eprintln!("skipping the conference room (needs ../shared/scenes/conference): {e}"),
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = pipeline
}
criterion_main!(benches);
