//! Peers on identical rays: raystream's single-ray and packet kernels against Embree 3 (`--features embree`, the
//! `embree` crate over Debian's libembree-dev) and obvhs's CWBVH (`--features obvhs`) on the same triangles and the
//! same ray sets, one thread, as ratios within one run. Without the features only raystream's own figures are
//! printed.
//!
//! ```text
//! cargo run --release --example peers --features embree,obvhs [-- SCENE.toml]
//! ```
//!
//! SCENE defaults to `scenes/conference.toml` (needs ../shared), falling back to the embedded scene. Ray sets:
//! camera rays of a 1024x768 view in 4x4 pixel tiles (coherent), and rays between random points inside the scene's
//! bounds (incoherent, as diffuse bounces are). Answers are compared ray by ray (hit or miss agree, `t` within 1e-4
//! relative).

use glam::Vec3;
use raystream::bvh::Bvh;
use raystream::ray::{Hit, Ray};
use raystream::rng::Pcg32;
use raystream::trace::{trace_closest, Kernel};
use std::time::Instant;

/// Camera rays through pixel centres in 4x4 pixel tiles, as the Embree harness orders them; the renderer's own
/// camera model, so these are the rays `raystream render` would trace.
fn camera_rays(cam: &raystream::scene::Camera, w: usize, h: usize) -> Vec<Ray> {
    let frame = raystream::generate::CameraFrame::new(cam, w as u32, h as u32);
    let mut rays = Vec::with_capacity(w * h);
    for ty in (0..h).step_by(4) {
        for tx in (0..w).step_by(4) {
            for y in ty..(ty + 4).min(h) {
                for x in tx..(tx + 4).min(w) {
                    let d = frame.direction(x as f32 + 0.5, y as f32 + 0.5);
                    rays.push(Ray { origin: cam.eye, direction: d, tnear: 0.0, tfar: f32::INFINITY });
                }
            }
        }
    }
    rays
}

fn random_rays(lo: Vec3, hi: Vec3, n: usize) -> Vec<Ray> {
    let mut rng = Pcg32::new(1);
    let mut p = || lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
    (0..n)
        .map(|_| {
            let (a, b) = (p(), p());
            Ray { origin: a, direction: (b - a).normalize_or(Vec3::Y), tnear: 0.0, tfar: f32::INFINITY }
        })
        .collect()
}

/// Median seconds of three runs of `f`, and its last answer.
fn time<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut secs = Vec::new();
    let mut out = None;
    for _ in 0..3 {
        let t = Instant::now();
        out = Some(f());
        secs.push(t.elapsed().as_secs_f64());
    }
    secs.sort_by(f64::total_cmp);
    (secs[1], out.expect("ran three times"))
}

/// Share of rays on which two answers agree: hit or miss, and `t` within 1e-4 relative.
#[cfg_attr(not(any(feature = "embree", feature = "obvhs")), allow(dead_code))] // only the peers compare answers
fn agreement(a: &[Hit], b: &[Hit]) -> f64 {
    let same = a
        .iter()
        .zip(b)
        .filter(|(x, y)| {
            (x.prim == Hit::MISS) == (y.prim == Hit::MISS)
                && (x.prim == Hit::MISS || (x.t - y.t).abs() <= 1e-4 * x.t.abs().max(1.0))
        })
        .count();
    same as f64 / a.len().max(1) as f64
}

fn main() -> Result<(), raystream::Error> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "scenes/conference.toml".into());
    let scene = match raystream::scene::load_scene(path.as_ref()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}; using the embedded scene");
            raystream::scene::default_scene()
        }
    };
    let tris = scene.geometry.triangles();
    let bvh = Bvh::build(&tris);
    let (lo, hi) = scene.geometry.bounds().unwrap_or((Vec3::ZERO, Vec3::ONE));
    let sets = [("camera", camera_rays(&scene.camera, 1024, 768)), ("incoherent", random_rays(lo, hi, 1 << 19))];
    println!("{} triangles, one thread, Mrays/s (median of 3)", tris.len());
    let mut answers = Vec::new();
    for (name, rays) in &sets {
        let mrays = |s: f64| rays.len() as f64 / s / 1e6;
        let (ts, single) = time(|| trace_closest(&bvh, rays, Kernel::Single, 1, 1).expect("valid packet"));
        let (tp, _) = time(|| trace_closest(&bvh, rays, Kernel::Packet, 16, 1).expect("valid packet"));
        let (tw, _) = time(|| trace_closest(&bvh, rays, Kernel::Wide, 1, 1).expect("valid packet"));
        println!(
            "{name:<11} raystream single {:>7.2}   raystream packet-16 {:>7.2}   raystream wide ({}) {:>7.2}",
            mrays(ts),
            mrays(tp),
            bvh.isa(),
            mrays(tw)
        );
        answers.push((ts, single));
    }
    #[cfg(feature = "embree")]
    embree_peer::report(&scene, &sets, &answers);
    #[cfg(feature = "obvhs")]
    obvhs_peer::report(&tris, &sets, &answers);
    #[cfg(not(any(feature = "embree", feature = "obvhs")))]
    {
        let _ = &answers; // only the peers read raystream's answers
        println!("(build with --features embree and/or obvhs for the peers on the same rays)");
    }
    Ok(())
}

#[cfg(feature = "embree")]
mod embree_peer {
    use embree::{Device, Geometry, IntersectContext, RayHit, Scene, TriangleMesh};
    use raystream::ray::{Hit, Ray};

    /// Builds an Embree scene of the same triangles (one mesh, so primID is raystream's triangle index), then
    /// traces each set one ray at a time (rtcIntersect1), timing the tracing only, and prints the ratio to
    /// raystream's single-ray kernel and the agreement of the answers.
    pub fn report(scene: &raystream::scene::Scene, sets: &[(&str, Vec<Ray>)], answers: &[(f64, Vec<Hit>)]) {
        let g = &scene.geometry;
        let device = Device::new();
        let mut mesh = TriangleMesh::unanimated(&device, g.indices.len(), g.positions.len());
        {
            let mut v = mesh.vertex_buffer.map();
            for (i, p) in g.positions.iter().enumerate() {
                v[i] = cgmath::Vector4::new(p.x, p.y, p.z, 0.0);
            }
            let mut t = mesh.index_buffer.map();
            for (i, tri) in g.indices.iter().enumerate() {
                t[i] = cgmath::Vector3::new(tri[0], tri[1], tri[2]);
            }
        }
        let mut geometry = Geometry::Triangle(mesh);
        geometry.commit();
        let mut es = Scene::new(&device);
        es.attach_geometry(geometry);
        let committed = es.commit();
        for ((name, rays), (ts, ours)) in sets.iter().zip(answers) {
            let trace = || -> Vec<Hit> {
                let mut ctx = IntersectContext::incoherent();
                rays.iter()
                    .map(|r| {
                        let o = cgmath::Vector3::new(r.origin.x, r.origin.y, r.origin.z);
                        let d = cgmath::Vector3::new(r.direction.x, r.direction.y, r.direction.z);
                        let mut rh = RayHit::new(embree::Ray::segment(o, d, r.tnear, r.tfar));
                        committed.intersect(&mut ctx, &mut rh);
                        if rh.hit.hit() {
                            Hit { t: rh.ray.tfar, prim: rh.hit.primID }
                        } else {
                            Hit::NONE
                        }
                    })
                    .collect()
            };
            let (te, hits) = super::time(trace);
            println!(
                "{name:<11} embree3 rtcIntersect1 {:>7.2}   embree / raystream single {:.2}x   agreement {:.4}%",
                rays.len() as f64 / te / 1e6,
                ts / te,
                100.0 * super::agreement(ours, &hits)
            );
        }
    }
}

#[cfg(feature = "obvhs")]
mod obvhs_peer {
    use glam::Vec3;
    use obvhs::{cwbvh::builder::build_cwbvh_from_tris, ray::RayHit, triangle::Triangle, BvhBuildParams};
    use raystream::ray::{Hit, Ray};

    /// Builds obvhs's compressed wide BVH8 (medium build preset) over the same triangles and traces each set one
    /// ray at a time with its CPU traversal and triangle test, timing the tracing only.
    pub fn report(tris: &[[Vec3; 3]], sets: &[(&str, Vec<Ray>)], answers: &[(f64, Vec<Hit>)]) {
        let ot: Vec<Triangle> =
            tris.iter().map(|t| Triangle { v0: t[0].into(), v1: t[1].into(), v2: t[2].into() }).collect();
        let bvh = build_cwbvh_from_tris(&ot, BvhBuildParams::medium_build(), &mut Default::default());
        for ((name, rays), (ts, ours)) in sets.iter().zip(answers) {
            let trace = || -> Vec<Hit> {
                rays.iter()
                    .map(|r| {
                        let ray = obvhs::ray::Ray::new(r.origin.into(), r.direction.into(), r.tnear, r.tfar);
                        let mut hit = RayHit::none();
                        if bvh.ray_traverse(ray, &mut hit, |ray, id| {
                            ot[bvh.primitive_indices[id] as usize].intersect(ray)
                        }) {
                            Hit { t: hit.t, prim: bvh.primitive_indices[hit.primitive_id as usize] }
                        } else {
                            Hit::NONE
                        }
                    })
                    .collect()
            };
            let (to, hits) = super::time(trace);
            println!(
                "{name:<11} obvhs cwbvh ray_traverse {:>7.2}   obvhs / raystream single {:.2}x   agreement {:.4}%",
                rays.len() as f64 / to / 1e6,
                ts / to,
                100.0 * super::agreement(ours, &hits)
            );
        }
    }
}
