//! Refit against rebuild (issue 11, section 3): a refit tree gives every kernel (single, packet, wide,
//! wide-packet, hybrid, on every ISA path this machine has) brute force's `(t, triangle)` bit for bit on the
//! deformed triangles; refitting an undeformed tree gives the build back bit for bit; triangles that become
//! degenerate are never hit and triangles that stop being degenerate are; the update API refits or rebuilds as
//! its policy says and refuses bad input. Generated geometry only: nothing here needs ../shared.

#[path = "common/random.rs"]
mod random;

use glam::Vec3;
use random::*;
use raystream::bvh::{
    brute_force_intersect, brute_force_occluded, BuildQuality, Bvh, Bvh4, Node, RebuildReason, RefitError,
    TriangleTest, UpdateAction, UpdatePolicy,
};
use raystream::ray::{Hit, Ray};
use raystream::simd::Isa;
use raystream::trace::{trace_closest, trace_occluded, Kernel};

/// Every kernel, packet size and ISA path: (kernel, packet size, ISA).
fn kernels() -> Vec<(Kernel, usize, Isa)> {
    let mut k = vec![(Kernel::Single, 1, Isa::Scalar)];
    k.extend([4, 16, 64, 256].map(|p| (Kernel::Packet, p, Isa::Scalar)));
    for isa in Isa::available() {
        k.push((Kernel::Wide, 1, isa));
        k.extend([4, 64, 256].map(|p| (Kernel::WidePacket, p, isa)));
        k.extend([16, 256].map(|p| (Kernel::Hybrid, p, isa)));
    }
    k
}

/// Traces `rays` through `bvh` with every kernel and checks each answer against brute force over `tris`, bit for
/// bit, closest hit and occlusion. Returns the hits.
fn check_all(bvh: &Bvh, tris: &[[Vec3; 3]], rays: &[Ray], label: &str) -> Vec<Hit> {
    let want: Vec<Hit> = rays.iter().map(|r| brute_force_intersect(tris, r, TriangleTest::Watertight)).collect();
    let want_occ: Vec<bool> = rays.iter().map(|r| brute_force_occluded(tris, r, TriangleTest::Watertight)).collect();
    for (kernel, packet, isa) in kernels() {
        let mut bvh = bvh.clone();
        bvh.set_isa(isa).unwrap();
        let what = format!("{label}: {kernel:?} x{packet} on {isa}");
        let hits = trace_closest(&bvh, rays, kernel, packet, 1).unwrap();
        let occ = trace_occluded(&bvh, rays, kernel, packet, 1).unwrap();
        for (i, r) in rays.iter().enumerate() {
            let (h, w) = (hits[i], want[i]);
            assert!(h.t.to_bits() == w.t.to_bits() && h.prim == w.prim, "{what}: ray {i} {r:?}: {h:?}, brute {w:?}");
            assert_eq!(occ[i], want_occ[i], "{what}: ray {i} {r:?} occlusion");
        }
    }
    want
}

/// Every node of `bvh`, depth first, as bits (boxes, index, meta).
fn node_bits(bvh: &Bvh) -> Vec<[u32; 8]> {
    let mut out = Vec::new();
    let mut stack = vec![0u32];
    while let Some(i) = stack.pop() {
        let n: &Node = bvh.node(i);
        let b = |v: [f32; 3]| v.map(f32::to_bits);
        let (lo, hi) = (b(n.min), b(n.max));
        out.push([lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], n.index, n.meta]);
        if !n.is_leaf() && !bvh.is_empty() {
            stack.extend([n.index, n.index + 1]);
        }
    }
    out
}

/// The wide tree's nodes and blocks as bits.
fn wide_bits(bvh: &Bvh) -> (Vec<u32>, Vec<u32>) {
    let w = bvh.wide();
    let nodes = w.nodes().iter().flat_map(|n| n.planes.iter().flatten().map(|x| x.to_bits())).collect();
    let blocks = w.blocks().iter().flat_map(|b| b.v.iter().flatten().flatten().map(|x| x.to_bits())).collect();
    (nodes, blocks)
}

/// A closed, bumpy sphere of shared vertices (a bunny stand-in: a closed mesh of small triangles).
fn blob(rings: u32, center: Vec3, radius: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let segments = 2 * rings;
    let mut pos = Vec::new();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let d = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
            let bump = 1.0 + 0.15 * (5.0 * theta).sin() * (3.0 * phi).cos();
            pos.push(center + radius * bump * d);
        }
    }
    let v = |r: u32, s: u32| r * segments + s % segments;
    let mut idx = Vec::new();
    for r in 0..rings {
        for s in 0..segments {
            let (a, b, c, d) = (v(r, s), v(r, s + 1), v(r + 1, s + 1), v(r + 1, s));
            // The poles' copies coincide: those triangles would be degenerate at the build and revive once the
            // copies move apart (a case of its own, below).
            if r != 0 {
                idx.push([a, b, c]);
            }
            if r != rings - 1 {
                idx.push([a, c, d]);
            }
        }
    }
    (pos, idx)
}

fn corners(pos: &[Vec3], idx: &[[u32; 3]]) -> Vec<[Vec3; 3]> {
    idx.iter().map(|t| t.map(|i| pos[i as usize])).collect()
}

/// Deformation `step` of a vertex: a twist about y, a travelling wave, a swelling, then jitter.
fn deform(p: Vec3, step: u32, rng: &mut Pcg32) -> Vec3 {
    let s = step as f32;
    let (sin, cos) = (0.4 * s * p.y).sin_cos();
    let twisted = Vec3::new(cos * p.x - sin * p.z, p.y, sin * p.x + cos * p.z);
    let wave = Vec3::new(0.0, 0.2 * (3.0 * p.x + s).sin(), 0.0);
    (twisted + wave) * (1.0 + 0.1 * s) + rng.vec3(-0.01, 0.01)
}

fn rays_for(rng: &mut Pcg32, scale: f32) -> Vec<Ray> {
    let mut rays = random_rays(rng, 300, scale);
    rays.extend(camera_rays(rng, 256, Vec3::new(0.3, 0.2, 4.0 * scale), true));
    rays
}

#[test]
fn refit_of_an_undeformed_tree_is_the_build_bit_for_bit() {
    let mut rng = Pcg32::new(11);
    let soup = soup(&mut rng, 700, true);
    let (pos, idx) = blob(24, Vec3::new(0.25, -0.5, 0.75), 1.5);
    for tris in [soup, corners(&pos, &idx)] {
        for quality in [BuildQuality::Fast, BuildQuality::Medium] {
            let built = Bvh::build_with(&tris, quality);
            let mut refit = built.clone();
            let wide_before = wide_bits(&built);
            refit.wide();
            let stats = refit.refit(&tris).unwrap();
            assert_eq!(node_bits(&refit), node_bits(&built), "{quality}: binary nodes");
            assert_eq!(wide_bits(&refit), wide_before, "{quality}: wide nodes and blocks");
            // The SAH sums in another order (f64): equal to a few ulps of f32.
            let s = built.stats();
            assert!((stats.sah_cost - s.sah_cost).abs() <= 1e-5 * s.sah_cost, "{quality}: {stats:?} {s:?}");
            assert!((stats.sah_block_cost - s.sah_block_cost).abs() <= 1e-5 * s.sah_block_cost);
            assert_eq!(refit.sah_costs(), (stats.sah_cost, stats.sah_block_cost));
            assert_eq!(stats.dormant, 0);
            // A Bvh4 collapsed by hand refits the same way.
            let mut w4 = Bvh4::from_bvh(&built);
            let before: Vec<u32> =
                w4.nodes().iter().flat_map(|n| n.planes.iter().flatten().map(|x| x.to_bits())).collect();
            w4.refit(&tris).unwrap();
            let after: Vec<u32> =
                w4.nodes().iter().flat_map(|n| n.planes.iter().flatten().map(|x| x.to_bits())).collect();
            assert_eq!(before, after, "{quality}: Bvh4");
        }
    }
}

#[test]
fn refit_of_a_spatial_split_tree_is_conservative() {
    // Long slivers crossing each other: the high-quality build clips them at split planes.
    let mut rng = Pcg32::new(5);
    let mut tris = soup(&mut rng, 300, false);
    for i in 0..60 {
        let y = i as f32 * 0.03 - 0.9;
        tris.push([Vec3::new(-1.0, y, -1.0), Vec3::new(1.0, y + 0.01, 1.0), Vec3::new(1.0, y, 0.98)]);
    }
    let built = Bvh::build_with(&tris, BuildQuality::High);
    assert!(built.stats().references > tris.len(), "the case must take spatial splits");
    let mut refit = built.clone();
    let stats = refit.refit(&tris).unwrap();
    // Whole-triangle boxes contain the clipped ones: never cheaper than the build.
    assert!(stats.sah_block_cost >= built.stats().sah_block_cost, "{stats:?} {:?}", built.stats());
    let rays = rays_for(&mut rng, 1.0);
    check_all(&refit, &tris, &rays, "high, undeformed");
    let moved: Vec<[Vec3; 3]> = tris.iter().map(|t| t.map(|p| deform(p, 2, &mut rng))).collect();
    refit.refit(&moved).unwrap();
    check_all(&refit, &moved, &rays, "high, deformed");
}

#[test]
fn every_kernel_matches_brute_force_through_random_deformations() {
    let mut rng = Pcg32::new(2026);
    let (pos, idx) = blob(16, Vec3::ZERO, 1.0);
    for quality in BuildQuality::ALL {
        // A soup whose corners move independently, and a closed mesh whose shared vertices move together.
        let mut soup_tris = soup(&mut rng, 400, true);
        let mut mesh_pos = pos.clone();
        let mut soup_bvh = Bvh::build_with(&soup_tris, quality);
        let mut mesh_bvh = Bvh::build_with(&corners(&mesh_pos, &idx), quality);
        for step in 1..=4 {
            for t in soup_tris.iter_mut() {
                // Degenerate triangles keep their NaN or coinciding corners: revival is its own test.
                if !raystream::bvh::is_degenerate(t) {
                    *t = t.map(|p| deform(p, step, &mut rng));
                }
            }
            let s = soup_bvh.refit(&soup_tris).unwrap();
            assert_eq!(s.dormant, 0);
            let scale = 1.0 + 0.1 * step as f32;
            check_all(&soup_bvh, &soup_tris, &rays_for(&mut rng, scale), &format!("{quality} soup step {step}"));
            for p in mesh_pos.iter_mut() {
                *p = deform(*p, step, &mut rng);
            }
            let tris = corners(&mesh_pos, &idx);
            mesh_bvh.refit(&tris).unwrap();
            let hits = check_all(&mesh_bvh, &tris, &rays_for(&mut rng, scale), &format!("{quality} mesh step {step}"));
            assert!(hits.iter().filter(|h| h.is_hit()).count() > 100, "the rays must meet the mesh");
        }
        // Far from the origin and a thousand times larger: the culling slack must follow the new scale.
        let far: Vec<[Vec3; 3]> =
            corners(&mesh_pos, &idx).iter().map(|t| t.map(|p| p * 1000.0 + Vec3::new(2.0e5, -3.0e4, 1.0e5))).collect();
        mesh_bvh.refit(&far).unwrap();
        let mut rays = Vec::new();
        for r in rays_for(&mut rng, 1.0) {
            let origin = r.origin * 1000.0 + Vec3::new(2.0e5, -3.0e4, 1.0e5);
            rays.push(Ray { origin, tnear: r.tnear * 1000.0, tfar: r.tfar * 1000.0, ..r });
        }
        let hits = check_all(&mesh_bvh, &far, &rays, &format!("{quality} mesh moved far and scaled up"));
        assert!(hits.iter().filter(|h| h.is_hit()).count() > 100);
    }
}

#[test]
fn degenerate_after_deformation_is_never_hit_and_valid_again_is_hit() {
    // A grid of unit quads in z = 0, rays straight down onto every triangle's centroid.
    let mut tris = Vec::new();
    for i in 0..12 {
        for j in 0..12 {
            let (x, y) = (i as f32, j as f32);
            let (a, b, c, d) = (
                Vec3::new(x, y, 0.0),
                Vec3::new(x + 1.0, y, 0.0),
                Vec3::new(x + 1.0, y + 1.0, 0.0),
                Vec3::new(x, y + 1.0, 0.0),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    let down = |t: &[Vec3; 3]| {
        let c = (t[0] + t[1] + t[2]) / 3.0;
        Ray { origin: Vec3::new(c.x, c.y, 10.0), direction: -Vec3::Z, tnear: 0.0, tfar: f32::INFINITY }
    };
    let rays: Vec<Ray> = tris.iter().map(down).collect();
    let mut bvh = Bvh::build(&tris);
    bvh.wide();
    // Collapse every third triangle to a segment (zero area) in place, and put a NaN in every seventh.
    let mut moved = tris.clone();
    for (k, t) in moved.iter_mut().enumerate() {
        if k % 3 == 0 {
            t[2] = (t[0] + t[1]) * 0.5;
        } else if k % 7 == 0 {
            t[1].z = f32::NAN;
        }
    }
    let lost = moved.iter().filter(|t| raystream::bvh::is_degenerate(t)).count();
    let stats = bvh.refit(&moved).unwrap();
    assert_eq!(stats.dormant, lost);
    let hits = check_all(&bvh, &moved, &rays, "collapsed");
    for (k, h) in hits.iter().enumerate() {
        let degenerate = raystream::bvh::is_degenerate(&moved[k]);
        // With its own triangle gone, a ray through a centroid meets no other (the grid does not overlap).
        assert_eq!(h.is_hit(), !degenerate, "ray {k}: {h:?}");
    }
    // Back to the grid: the same tree (no rebuild) hits every triangle again, at exactly 10.
    bvh.refit(&tris).unwrap();
    let hits = check_all(&bvh, &tris, &rays, "restored");
    for (k, h) in hits.iter().enumerate() {
        assert_eq!((h.t, h.prim), (10.0, k as u32), "ray {k}");
    }
}

#[test]
fn degenerate_at_the_build_then_valid_is_hit_after_a_rebuild() {
    // Triangles 0 and 5 start as points and open up later: no leaf holds them, so refit refuses and update
    // rebuilds.
    let open = |k: usize, s: f32| {
        let o = Vec3::new(k as f32 * 3.0, 0.0, 0.0);
        [o, o + Vec3::new(2.0 * s, 0.0, 0.0), o + Vec3::new(0.0, 2.0 * s, 0.0)]
    };
    let frame = |s: f32| -> Vec<[Vec3; 3]> { (0..8).map(|k| open(k, if k % 5 == 0 { s } else { 1.0 })).collect() };
    let mut bvh = Bvh::build(&frame(0.0));
    assert_eq!(bvh.stats().degenerate, 2);
    let grown = frame(1.0);
    assert_eq!(bvh.clone().refit(&grown), Err(RefitError::Revived { triangle: 0 }));
    let report = bvh.update(&grown, UpdatePolicy::REFIT).unwrap();
    assert_eq!(report.action, UpdateAction::Rebuild(RebuildReason::Revived { triangle: 0 }));
    assert_eq!(bvh.stats().degenerate, 0);
    let rays: Vec<Ray> = (0..8)
        .map(|k| Ray {
            origin: Vec3::new(k as f32 * 3.0 + 0.5, 0.5, 4.0),
            direction: -Vec3::Z,
            tnear: 0.0,
            tfar: f32::INFINITY,
        })
        .collect();
    let hits = check_all(&bvh, &grown, &rays, "revived");
    for (k, h) in hits.iter().enumerate() {
        assert_eq!((h.t, h.prim), (4.0, k as u32), "ray {k}");
    }
    // And from now on it refits.
    assert_eq!(bvh.update(&frame(1.5), UpdatePolicy::REFIT).unwrap().action, UpdateAction::Refit);
}

#[test]
fn update_refits_or_rebuilds_as_the_policy_says() {
    let mut rng = Pcg32::new(77);
    let tris = soup(&mut rng, 500, false);
    let mut bvh = Bvh::build(&tris);
    // A small move: the default policy refits.
    let nudged: Vec<[Vec3; 3]> = tris.iter().map(|t| t.map(|p| p + rng.vec3(-1e-3, 1e-3))).collect();
    let r = bvh.update(&nudged, UpdatePolicy::default()).unwrap();
    assert_eq!(r.action, UpdateAction::Refit);
    assert!(r.sah_ratio > 0.99 && r.sah_ratio < 1.01, "{r:?}");
    assert_eq!(r.rebuild_time, std::time::Duration::ZERO);
    // Every triangle sent somewhere else: the boxes of the old topology span the whole soup.
    let mut shuffled = nudged.clone();
    for i in (1..shuffled.len()).rev() {
        let j = rng.below(i as u32 + 1) as usize;
        let (a, b) = (shuffled[i][0], shuffled[j][0]);
        shuffled[i] = shuffled[i].map(|p| p - a + b);
        shuffled[j] = shuffled[j].map(|p| p - b + a);
    }
    let mut always_refit = bvh.clone();
    let r = always_refit.update(&shuffled, UpdatePolicy::REFIT).unwrap();
    assert_eq!(r.action, UpdateAction::Refit);
    assert!(r.sah_ratio > UpdatePolicy::DEFAULT_MAX_SAH_RATIO, "{r:?}");
    let r = bvh.update(&shuffled, UpdatePolicy::default()).unwrap();
    assert_eq!(r.action, UpdateAction::Rebuild(RebuildReason::Degraded));
    assert!(r.sah_ratio > UpdatePolicy::DEFAULT_MAX_SAH_RATIO, "{r:?}");
    // The rebuilt tree is the fresh build of the new triangles, and both trees trace exactly.
    let fresh = Bvh::build(&shuffled);
    assert_eq!(node_bits(&bvh), node_bits(&fresh));
    assert_eq!(r.sah_cost, fresh.stats().sah_cost);
    let rays = rays_for(&mut rng, 1.0);
    check_all(&bvh, &shuffled, &rays, "rebuilt");
    check_all(&always_refit, &shuffled, &rays, "refit after a shuffle");
    // Always rebuild; and a rebuild keeps the forced SIMD path.
    let mut b = Bvh::build(&tris);
    b.set_isa(Isa::Scalar).unwrap();
    let r = b.update(&nudged, UpdatePolicy::REBUILD).unwrap();
    assert!(r.rebuilt());
    assert_eq!(b.isa(), Isa::Scalar);
}

#[test]
fn bad_updates_are_refused_and_change_nothing() {
    let tris = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 3];
    let mut bvh = Bvh::build(&tris);
    let before = node_bits(&bvh);
    let e = bvh.refit(&tris[..2]).unwrap_err();
    assert_eq!(e, RefitError::TriangleCount { expected: 3, found: 2 });
    assert_eq!(e.to_string(), "2 triangles given to refit a BVH built over 3");
    assert!(bvh.update(&[tris[0]; 4], UpdatePolicy::default()).is_err());
    assert_eq!(node_bits(&bvh), before);
    // An empty tree refits to an empty tree.
    let mut empty = Bvh::build(&[]);
    empty.refit(&[]).unwrap();
    assert!(empty.is_empty());
    let mut w4 = Bvh4::from_bvh(&bvh);
    assert_eq!(w4.refit(&tris[..1]), Err(RefitError::TriangleCount { expected: 3, found: 1 }));
}

mod common;

/// The mixed scene with its sphere and box moved: the camera sees the deformation.
fn moved_scene(scene: &raystream::scene::Scene, step: u32) -> Vec<Vec3> {
    let mut rng = Pcg32::new(step as u64);
    scene
        .geometry
        .positions
        .iter()
        .map(|&p| p + Vec3::new(0.05 * step as f32, 0.0, 0.0) + rng.vec3(-0.02, 0.02))
        .collect()
}

#[test]
fn renderer_update_renders_what_a_fresh_renderer_renders() {
    use raystream::policy::Policy;
    use raystream::render::{RenderOptions, Renderer};
    let mut scene = common::mixed_scene(48, 36);
    let mut renderer = Renderer::new(&scene).unwrap();
    let options = RenderOptions::default();
    for step in 1..=3 {
        let positions = moved_scene(&scene, step);
        scene.set_positions(&positions).unwrap();
        let report = renderer.update(&scene).unwrap();
        assert!(report.sah_ratio.is_finite(), "{report:?}");
        let fresh = Renderer::new(&scene).unwrap();
        let (a, b) =
            (renderer.render(&Policy::RayType, &options).unwrap(), fresh.render(&Policy::RayType, &options).unwrap());
        let bits = |o: &raystream::render::RenderOutput| o.image.rgb.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
        assert!(bits(&a) == bits(&b), "step {step}: the updated renderer's image differs from a fresh one's");
    }
}

#[test]
fn bad_positions_are_refused_with_a_clear_error() {
    use raystream::render::Renderer;
    let mut scene = common::mixed_scene(16, 12);
    let mut renderer = Renderer::new(&scene).unwrap();
    let n = scene.geometry.positions.len();
    let e = scene.set_positions(&vec![Vec3::ZERO; n - 1]).unwrap_err();
    assert_eq!(e.to_string(), format!("{} vertex positions given for a scene of {n} vertices", n - 1));
    let mut bad = scene.geometry.positions.clone();
    bad[7].y = f32::NAN;
    let e = scene.set_positions(&bad).unwrap_err();
    assert_eq!(e.to_string(), format!("vertex 7: position {} is not finite", bad[7]));
    assert!(scene.geometry.positions[7].is_finite(), "a refused update leaves the scene as it was");
    // Renderer::update checks too (a scene whose positions were set by hand).
    let mut by_hand = scene.clone();
    by_hand.geometry.positions[3].x = f32::INFINITY;
    let e = renderer.update(&by_hand).err().unwrap();
    assert_eq!(e.to_string(), format!("vertex 3: position {} is not finite", by_hand.geometry.positions[3]));
    let mut more = scene.clone();
    common::add_triangle(&mut more, [Vec3::ZERO, Vec3::X, Vec3::Y], 0);
    let e = renderer.update(&more).err().unwrap();
    assert!(
        e.to_string().starts_with(&format!(
            "the scene has {} triangles and the renderer {}",
            more.geometry.len(),
            scene.geometry.len()
        )),
        "{e}"
    );
}
