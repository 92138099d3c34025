//! Traversal throughput: single-ray and packet kernels on a generated scene, and on the conference room when
//! `../shared` is present (primary camera rays and random rays from inside the room).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glam::Vec3;
use raystream::bvh::Bvh;
use raystream::ray::{Ray, RaySoa};
use raystream::rng::Pcg32;
use std::hint::black_box;
use std::path::Path;

/// A sphere-ish blob of small triangles: 100k of them.
fn generated() -> Vec<[Vec3; 3]> {
    let mut rng = Pcg32::new(1);
    (0..100_000)
        .map(|_| {
            let c = rng.direction() * (0.5 + rng.next_f32() * 0.5);
            [c + rng.vec3(-0.01, 0.01), c + rng.vec3(-0.01, 0.01), c + rng.vec3(-0.01, 0.01)]
        })
        .collect()
}

fn load_obj(path: &Path) -> Option<Vec<[Vec3; 3]>> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj(path, &opts).ok()?;
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let v = |i: u32| Vec3::new(p[3 * i as usize], p[3 * i as usize + 1], p[3 * i as usize + 2]);
        tris.extend(m.mesh.indices.chunks_exact(3).map(|f| [v(f[0]), v(f[1]), v(f[2])]));
    }
    Some(tris)
}

/// Camera rays in 4x4 tiles (consecutive rays form one tile), as the Embree harness orders them.
fn camera(eye: Vec3, at: Vec3, w: usize, h: usize, fov_deg: f32) -> Vec<Ray> {
    let fwd = (at - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let s = (fov_deg.to_radians() * 0.5).tan();
    let mut rays = Vec::with_capacity(w * h);
    for ty in (0..h).step_by(4) {
        for tx in (0..w).step_by(4) {
            for y in ty..ty + 4 {
                for x in tx..tx + 4 {
                    let px = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * s * w as f32 / h as f32;
                    let py = (1.0 - (y as f32 + 0.5) / h as f32 * 2.0) * s;
                    let d = (fwd + right * px + up * py).normalize();
                    rays.push(Ray { origin: eye, direction: d, tnear: 0.0, tfar: f32::INFINITY });
                }
            }
        }
    }
    rays
}

fn random_rays(n: usize, centre: Vec3, extent: f32) -> Vec<Ray> {
    let mut rng = Pcg32::new(2);
    (0..n)
        .map(|_| Ray {
            origin: centre + rng.vec3(-extent, extent),
            direction: rng.direction(),
            tnear: 0.0,
            tfar: f32::INFINITY,
        })
        .collect()
}

fn bench_set(c: &mut Criterion, group: &str, bvh: &Bvh, sets: &[(&str, Vec<Ray>)]) {
    let mut g = c.benchmark_group(group);
    g.sample_size(10);
    for (name, rays) in sets {
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_with_input(BenchmarkId::new("single", name), rays, |b, rays| {
            b.iter(|| rays.iter().map(|r| bvh.intersect(r).prim as u64).sum::<u64>())
        });
        g.bench_with_input(BenchmarkId::new("occluded", name), rays, |b, rays| {
            b.iter(|| rays.iter().filter(|r| bvh.occluded(r)).count())
        });
        let cols = RaySoa::new(rays);
        for size in [16, 64] {
            g.bench_with_input(BenchmarkId::new(format!("packet{size}"), name), &cols, |b, v| {
                let (mut t, mut p) = (vec![0.0; size], vec![0; size]);
                b.iter(|| {
                    let mut s = 0;
                    while s + size <= v.len() {
                        let e = s + size;
                        bvh.intersect_packet(v.packet(s..e), &mut t, &mut p);
                        black_box(&p);
                        s = e;
                    }
                })
            });
        }
    }
    g.finish();
}

fn traverse(c: &mut Criterion) {
    let tris = generated();
    let bvh = Bvh::build(&tris);
    let sets = [
        ("primary", camera(Vec3::new(0.0, 0.3, 3.0), Vec3::ZERO, 256, 256, 40.0)),
        ("random", random_rays(65536, Vec3::ZERO, 0.5)),
    ];
    bench_set(c, "generated", &bvh, &sets);

    let conf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/conference/conference.obj");
    match load_obj(&conf) {
        Some(tris) => {
            let bvh = Bvh::build(&tris);
            let sets = [
                ("primary", camera(Vec3::new(1500.0, 450.0, 500.0), Vec3::new(0.0, 100.0, -400.0), 512, 384, 60.0)),
                ("random", random_rays(65536, Vec3::new(0.0, 300.0, -200.0), 400.0)),
            ];
            bench_set(c, "conference", &bvh, &sets);
        }
        None => eprintln!("skipping: {} not present", conf.display()),
    }

    let mut g = c.benchmark_group("build");
    g.sample_size(10);
    g.throughput(Throughput::Elements(tris.len() as u64));
    g.bench_function("generated", |b| b.iter(|| Bvh::build(black_box(&tris))));
    g.finish();
}

criterion_group!(benches, traverse);
criterion_main!(benches);
