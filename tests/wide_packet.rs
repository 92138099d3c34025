//! The SIMD packet kernels and the hybrid over the BVH8, on every ISA path this machine has, at every lane width
//! (4, 8, 16), several packet sizes and hybrid thresholds, against the single-ray BVH8 kernel and brute force,
//! bit for bit: random soups, camera packets (coherent and of mixed signs), the built-in scene, hard cases (far
//! small triangles, NaN rays, empty intervals, empty and partially active packets) and the real scenes when
//! present. Exact work counts on hand-made trees.

#[path = "common/random.rs"]
mod random;

use glam::Vec3;
use random::*;
use raystream::bvh::wide::{PacketOptions, PacketScratch, PacketWidth};
use raystream::bvh::{brute_force_intersect, brute_force_occluded, Bvh, Bvh8, TraversalCounters, TriangleTest};
use raystream::ray::{Hit, Ray, RaySoa};
use raystream::simd::Isa;
use std::path::Path;

/// Packet sizes: a lone ray, a partial 2x2, 2x2, 4x4, 8x8 less one, 16x16.
const SIZES: [usize; 6] = [1, 3, 4, 16, 63, 256];
/// Hybrid thresholds: the pure packet kernel, a few rays, half an 8x8 packet, everything single.
const SINGLE_AT: [u32; 4] = [0, 2, 32, 256];

fn same(a: Hit, b: Hit) -> bool {
    a.t.to_bits() == b.t.to_bits() && a.prim == b.prim
}

fn packet_hits(tree: &Bvh8, rays: &[Ray], size: usize, opts: PacketOptions) -> Vec<Hit> {
    let soa = RaySoa::new(rays);
    let (mut t, mut prim) = (vec![0.0; rays.len()], vec![0; rays.len()]);
    tree.intersect_packets(
        soa.packet(0..rays.len()),
        size,
        &mut t,
        &mut prim,
        opts,
        &mut PacketScratch::default(),
        None,
    );
    t.iter().zip(&prim).map(|(&t, &prim)| Hit { t, prim }).collect()
}

fn packet_occluded(tree: &Bvh8, rays: &[Ray], size: usize, opts: PacketOptions) -> Vec<bool> {
    let soa = RaySoa::new(rays);
    let mut occ = vec![false; rays.len()];
    tree.occluded_packets(soa.packet(0..rays.len()), size, &mut occ, opts, &mut PacketScratch::default(), None);
    occ
}

/// Every packet kernel (ISA path x width x size x threshold) against the single-ray BVH8 answers (which
/// tests/wide.rs checks against brute force), and those against `brute` when given. Returns the hits.
fn check(tris: &[[Vec3; 3]], rays: &[Ray], brute: bool, label: &str) -> usize {
    let bvh = Bvh::build(tris);
    let reference = Bvh8::from_bvh(&bvh).with_isa(Isa::Scalar).unwrap();
    let want: Vec<Hit> = rays.iter().map(|r| reference.intersect(r)).collect();
    let want_occ: Vec<bool> = rays.iter().map(|r| reference.occluded(r)).collect();
    if brute {
        for (i, r) in rays.iter().enumerate() {
            assert!(same(want[i], brute_force_intersect(tris, r, TriangleTest::Watertight)), "{label}: ray {i}");
            assert_eq!(want_occ[i], brute_force_occluded(tris, r, TriangleTest::Watertight), "{label}: ray {i}");
        }
    }
    for isa in Isa::available() {
        let tree = Bvh8::from_bvh(&bvh).with_isa(isa).unwrap();
        for width in PacketWidth::ALL {
            for size in SIZES {
                for single_at in SINGLE_AT {
                    let opts = PacketOptions { width, single_at };
                    let what = format!("{label}: {isa}, {width} lanes, packets of {size}, single at {single_at}");
                    let got = packet_hits(&tree, rays, size, opts);
                    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                        assert!(same(*g, *w), "{what}: ray {i} {:?}: {g:?}, single ray {w:?}", rays[i]);
                    }
                    let occ = packet_occluded(&tree, rays, size, opts);
                    for (i, (g, w)) in occ.iter().zip(&want_occ).enumerate() {
                        assert_eq!(g, w, "{what}: ray {i} {:?} occlusion", rays[i]);
                    }
                }
            }
        }
    }
    want.iter().filter(|h| h.is_hit()).count()
}

fn ray(origin: Vec3, direction: Vec3) -> Ray {
    Ray { origin, direction, tnear: 0.0, tfar: f32::INFINITY }
}

#[test]
fn soups_and_camera_packets_agree_with_brute_force() {
    let mut rng = Pcg32::new(81);
    let tris = soup(&mut rng, 600, true);
    let mut rays = camera_rays(&mut rng, 256, Vec3::new(0.2, 0.4, -3.0), false);
    rays.extend(camera_rays(&mut rng, 256, Vec3::new(0.0, 0.0, 0.0), true));
    rays.extend(random_rays(&mut rng, 256, 1.0));
    let hits = check(&tris, &rays, true, "soup");
    assert!(hits > rays.len() / 4, "only {hits} hits");
}

/// A pinhole camera's packets (every origin the same bits), and the same packets with one ray per 16 moved by
/// one ulp on one axis, or with `-0.0` for the eye's `0.0`: every kernel agrees with the single-ray kernel bit for
/// bit. Issue 9 §3 allows a common-origin shortcut only where the origin is shared; this is the case a shortcut
/// that trusted a plan, or compared origins as numbers (`-0.0 == 0.0`), would get wrong (docs/kernels.md,
/// "Common-origin packets").
#[test]
fn shared_origin_packets_and_origins_one_ulp_apart() {
    let mut rng = Pcg32::new(85);
    let tris = soup(&mut rng, 400, false);
    let eye = Vec3::new(0.0, 0.1, -3.0);
    let shared = camera_rays(&mut rng, 256, eye, false);
    assert!(shared.iter().all(|r| r.origin.to_array().map(f32::to_bits) == eye.to_array().map(f32::to_bits)));
    let mut rays = shared.clone();
    for axis in 1..3 {
        let mut moved = shared.clone();
        for r in moved.iter_mut().skip(5).step_by(16) {
            let o = &mut r.origin[axis];
            *o = f32::from_bits(o.to_bits() + 1);
        }
        rays.extend(moved);
    }
    let mut signed = shared.clone();
    for r in signed.iter_mut().skip(9).step_by(16) {
        r.origin.x = -0.0;
    }
    assert!(signed[9].origin.x.to_bits() != shared[9].origin.x.to_bits() && signed[9].origin.x == 0.0);
    rays.extend(signed);
    let hits = check(&tris, &rays, true, "shared origin");
    assert!(hits > rays.len() / 4, "only {hits} hits");
}

#[test]
fn grid_faces_in_slab_planes() {
    let mut rng = Pcg32::new(82);
    let tris = grid_boxes();
    let mut rays = Vec::new();
    // Packets whose rays run along box faces: every origin on a grid plane, one direction per packet.
    for p in 0..16 {
        let d = if p % 2 == 0 { Vec3::new(1.0, 0.0, 0.0) } else { rng.direction() };
        for k in 0..16 {
            rays.push(ray(Vec3::new(-2.0, (k / 4) as f32 * 0.5 - 1.0, (k % 4) as f32 * 0.5 - 1.0), d));
        }
    }
    check(&tris, &rays, true, "grid");
}

#[test]
fn built_in_scene() {
    let scene = raystream::scene::default_scene();
    let tris = scene.geometry.triangles();
    let mut rng = Pcg32::new(83);
    let (lo, hi) = scene.geometry.bounds().expect("the default scene has geometry");
    let c = (lo + hi) * 0.5;
    let mut rays = camera_rays(&mut rng, 1024, scene.camera.eye, false);
    for r in &mut rays {
        r.direction = (c - scene.camera.eye).normalize() + (r.direction - r.direction.dot(Vec3::Y) * Vec3::Y) * 0.3;
    }
    // Secondary-like rays: from points in the scene, any direction, with shadow-ray intervals.
    for i in 0..512 {
        let o = lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        rays.push(Ray {
            origin: o,
            direction: rng.direction(),
            tnear: 1e-3,
            tfar: if i % 2 == 0 { 0.5 } else { f32::INFINITY },
        });
    }
    let hits = check(&tris, &rays, false, "default scene");
    assert!(hits > rays.len() / 4, "only {hits} hits");
}

/// Far small triangles (the error bound decides), NaN rays, empty and reversed intervals, zero directions,
/// packets in which only a few rays can hit anything (the rest NaN or with empty intervals).
#[test]
fn hard_cases() {
    let mut tris = Vec::new();
    let mut rng = Pcg32::new(84);
    for k in 0..40 {
        let c = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 2.0e4 + k as f32);
        let s = 10f32.powi(-(k % 4)) * 0.05;
        tris.push([c, c + Vec3::new(s, 0.0, 0.0), c + Vec3::new(0.0, s, 0.0)]);
    }
    tris.extend(shapes_near_origin());
    let eye = Vec3::new(0.0, 0.0, -5.0);
    let mut rays = Vec::new();
    for t in tris.iter().take(40) {
        let aim = (t[0] + t[1] + t[2]) / 3.0 - eye;
        rays.push(ray(eye, aim));
        rays.push(ray(eye, aim.normalize()));
    }
    let nan = f32::NAN;
    for i in 0..176 {
        let mut r = ray(eye, Vec3::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), 1.0));
        match i % 8 {
            0 => r.origin.x = nan,
            1 => r.direction = Vec3::new(nan, 0.0, 1.0),
            2 => (r.tnear, r.tfar) = (3.0, 1.0),
            3 => r.tnear = nan,
            4 => r.tfar = nan,
            5 => r.direction = Vec3::ZERO,
            6 => (r.tnear, r.tfar) = (5.0, 5.0),
            _ => {}
        }
        rays.push(r);
    }
    let hits = check(&tris, &rays, true, "hard cases");
    assert!(hits > 20, "only {hits} hits");
}

fn shapes_near_origin() -> Vec<[Vec3; 3]> {
    raystream::scene::shapes::icosphere(Vec3::ZERO, 1.0, 2).triangles()
}

#[test]
fn empty_packets_and_empty_trees() {
    let tris = shapes_near_origin();
    let tree = Bvh8::from_bvh(&Bvh::build(&tris));
    assert!(packet_hits(&tree, &[], 16, PacketOptions::packet(tree.isa())).is_empty());
    let empty = Bvh8::from_bvh(&Bvh::build(&[]));
    let rays = vec![ray(Vec3::new(0.0, 0.0, -3.0), Vec3::Z); 5];
    for opts in [PacketOptions::packet(empty.isa()), PacketOptions::hybrid(empty.isa())] {
        assert!(packet_hits(&empty, &rays, 4, opts).iter().all(|h| same(*h, Hit::NONE)));
        assert!(packet_occluded(&empty, &rays, 4, opts).iter().all(|o| !o));
    }
}

/// Work counts on a hand-made tree: eight walls across the x axis (one leaf each under the root), a packet of
/// four parallel rays along +x, on every path and width.
#[test]
fn counters_are_exact_on_a_hand_made_tree() {
    let wall = |x0: f32| [Vec3::new(x0, -1.0, -1.0), Vec3::new(x0, 1.0, -1.0), Vec3::new(x0, 0.0, 1.0)];
    let tris: Vec<[Vec3; 3]> = (0..8).map(|k| wall(k as f32 * 10.0)).collect();
    let bvh = Bvh::build(&tris);
    for isa in Isa::available() {
        let tree = Bvh8::from_bvh(&bvh).with_isa(isa).unwrap();
        assert_eq!((tree.stats().nodes, tree.stats().leaves), (1, 8), "one root over eight leaves");
        let rays: Vec<Ray> =
            (0..4).map(|k| ray(Vec3::new(-5.0, 0.1 * k as f32 - 0.2, 0.0), Vec3::new(1.0, 0.0, 0.0))).collect();
        let soa = RaySoa::new(&rays);
        for width in PacketWidth::ALL {
            let opts = PacketOptions { width, single_at: 0 };
            let mut c = TraversalCounters::default();
            let (mut t, mut p) = ([0.0; 4], [0; 4]);
            tree.intersect_packets(
                soa.packet(0..4),
                4,
                &mut t,
                &mut p,
                opts,
                &mut PacketScratch::default(),
                Some(&mut c),
            );
            assert_eq!(p, [0; 4], "{isa}/{width}: the nearest wall");
            // The root: 8 box tests for the first ray, which hits every wall's box, so the children are stacked
            // with all four rays. The nearest leaf tests its box against the four rays (4) and its triangle
            // against them (4); each ray finds its hit at t = 5. Each of the 7 farther leaves is then popped with
            // an entry distance beyond the first ray's new bound: the first ray is dropped and the 3 others are
            // tested against the leaf's box (3 box tests), which they miss by the same bound, so the leaf is
            // culled without a packet visit.
            let want = TraversalCounters { box_tests: 8 + 4 + 7 * 3, prim_tests: 4, packet_nodes: 2, active_lanes: 8 };
            assert_eq!(c, want, "{isa}/{width}: closest hit");
            let mut c = TraversalCounters::default();
            let mut occ = [false; 4];
            tree.occluded_packets(soa.packet(0..4), 4, &mut occ, opts, &mut PacketScratch::default(), Some(&mut c));
            assert_eq!(occ, [true; 4]);
            // Any hit: the root (8 box tests, 4 rays), then the nearest leaf (4 box tests) closes all four rays
            // (4 triangle tests) and the walk ends.
            let want = TraversalCounters { box_tests: 8 + 4, prim_tests: 4, packet_nodes: 2, active_lanes: 8 };
            assert_eq!(c, want, "{isa}/{width}: any hit");
            // The hybrid at 4 takes the whole packet ray by ray from the root: the single-ray counts, four times.
            let mut single = TraversalCounters::default();
            for r in &rays {
                tree.intersect_counted(r, &mut single);
            }
            let mut c = TraversalCounters::default();
            let opts = PacketOptions { width, single_at: 4 };
            tree.intersect_packets(
                soa.packet(0..4),
                4,
                &mut t,
                &mut p,
                opts,
                &mut PacketScratch::default(),
                Some(&mut c),
            );
            assert_eq!(c, single, "{isa}/{width}: hybrid below its threshold is the single-ray kernel");
            // A packet of mixed direction signs (two rays along +x, two along -x from beyond the last wall) fails
            // the hybrid's coherence test and goes ray by ray from the root at the default switch point: exactly
            // the single-ray counts and answers, closest hit and any hit (the nearest wall for each direction).
            let mixed: Vec<Ray> = (0..4)
                .map(|k| match k {
                    0 | 1 => ray(Vec3::new(-5.0, 0.1 * k as f32, 0.0), Vec3::new(1.0, 0.0, 0.0)),
                    _ => ray(Vec3::new(75.0, 0.1 * k as f32, 0.0), Vec3::new(-1.0, 0.0, 0.0)),
                })
                .collect();
            let msoa = RaySoa::new(&mixed);
            let opts = PacketOptions { width, single_at: 2 };
            let (mut single, mut single_any) = (TraversalCounters::default(), TraversalCounters::default());
            for r in &mixed {
                tree.intersect_counted(r, &mut single);
                tree.occluded_counted(r, &mut single_any);
            }
            let mut c = TraversalCounters::default();
            let mut sc = PacketScratch::default();
            tree.intersect_packets(msoa.packet(0..4), 4, &mut t, &mut p, opts, &mut sc, Some(&mut c));
            assert_eq!(p, [0, 0, 7, 7], "{isa}/{width}: mixed signs, the nearest wall each way");
            let want: Vec<u32> = mixed.iter().map(|r| tree.intersect(r).t.to_bits()).collect();
            assert_eq!(t.map(f32::to_bits).to_vec(), want, "{isa}/{width}: mixed signs, the single-ray distances");
            assert_eq!(c, single, "{isa}/{width}: mixed signs go ray by ray from the root, closest hit");
            let mut c = TraversalCounters::default();
            let mut occ = [false; 4];
            tree.occluded_packets(msoa.packet(0..4), 4, &mut occ, opts, &mut sc, Some(&mut c));
            assert_eq!(occ, [true; 4], "{isa}/{width}: mixed signs, occlusion");
            assert_eq!(c, single_any, "{isa}/{width}: mixed signs go ray by ray from the root, any hit");
        }
    }
}

fn shared() -> Option<std::path::PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    p.join("scenes").exists().then_some(p)
}

/// The conference room with the Embree harness's ray sets (a slice of each, in the files' packet order), every
/// path, width and the default options. Needs `../shared` and `/work/rays`; says so when absent.
#[test]
fn conference_ray_sets_when_present() {
    let (Some(shared), true) = (shared(), Path::new("/work/rays/conference/primary.rays").exists()) else {
        eprintln!("NOT RUN: ../shared or /work/rays is absent; the conference checks need both");
        return;
    };
    let tris = load_obj(&shared.join("scenes/conference/conference.obj"));
    let bvh = Bvh::build(&tris);
    let reference = Bvh8::from_bvh(&bvh);
    for set in ["primary", "reflection", "diffuse", "shadow"] {
        let all = raystream::trace::read_rays(Path::new(&format!("/work/rays/conference/{set}.rays"))).unwrap();
        let rays: Vec<Ray> = all.iter().skip(all.len() / 3).take(8192).copied().collect();
        let want: Vec<Hit> = rays.iter().map(|r| reference.intersect(r)).collect();
        let want_occ: Vec<bool> = rays.iter().map(|r| reference.occluded(r)).collect();
        for isa in Isa::available() {
            let tree = Bvh8::from_bvh(&bvh).with_isa(isa).unwrap();
            for width in PacketWidth::ALL {
                for (size, single_at) in [(64, 0), (256, 0), (64, 4)] {
                    let opts = PacketOptions { width, single_at };
                    let got = packet_hits(&tree, &rays, size, opts);
                    let bad = got.iter().zip(&want).filter(|(g, w)| !same(**g, **w)).count();
                    assert_eq!(bad, 0, "conference {set}: {isa}/{width}, {size}, single at {single_at}");
                    let occ = packet_occluded(&tree, &rays, size, opts);
                    assert_eq!(occ, want_occ, "conference {set} occlusion: {isa}/{width}, {size}");
                }
            }
        }
    }
}
