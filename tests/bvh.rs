//! BVH kernels against brute force, and against each other, on random soups and the bunny.

use glam::Vec3;
use raystream::bvh::{
    brute_force_intersect, brute_force_occluded, is_degenerate, Bvh, TraversalCounters, TriangleTest,
};
use raystream::ray::{Hit, Ray, RaySoa, MAX_PACKET};
use raystream::rng::Pcg32;
use std::path::Path;

/// Triangles scattered in [-1, 1]^3, sizes from slivers to large, a share of them degenerate when asked.
fn soup(rng: &mut Pcg32, n: usize, degenerate: bool) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|i| {
            let c = rng.vec3(-1.0, 1.0);
            let size = 0.02 * 10f32.powf(rng.range(-1.0, 1.5));
            let mut t = [c + rng.direction() * size, c + rng.direction() * size, c + rng.direction() * size];
            if degenerate && i % 7 == 3 {
                match rng.below(4) {
                    0 => t[2] = t[0],
                    1 => t[2] = t[0] + (t[1] - t[0]) * 0.5,
                    2 => t[1].x = f32::NAN,
                    _ => t[0].y = f32::INFINITY,
                }
            }
            t
        })
        .collect()
}

/// Axis-aligned quads on a grid: faces lying exactly in slab planes, shared edges, exact float coordinates.
fn grid_boxes() -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            let (x, z) = (i as f32 * 0.5 - 1.0, j as f32 * 0.5 - 1.0);
            let (a, b, c, d) = (
                Vec3::new(x, 0.0, z),
                Vec3::new(x + 0.5, 0.0, z),
                Vec3::new(x + 0.5, 0.0, z + 0.5),
                Vec3::new(x, 0.0, z + 0.5),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
            // Walls standing on the floor: planes x = const.
            let up = Vec3::new(0.0, 0.5, 0.0);
            tris.push([a, d, d + up]);
            tris.push([a, d + up, a + up]);
        }
    }
    tris
}

fn random_rays(rng: &mut Pcg32, n: usize, scale: f32) -> Vec<Ray> {
    (0..n)
        .map(|i| {
            let (origin, direction) = if i % 2 == 0 {
                // From inside the soup's box, any direction.
                (rng.vec3(-scale, scale), rng.direction() * rng.range(0.5, 2.0))
            } else {
                // From outside, aimed at a point inside.
                let o = rng.direction() * 3.0 * scale;
                (o, rng.vec3(-scale, scale) - o)
            };
            let (tnear, tfar) = match i % 5 {
                0 => (0.0, f32::INFINITY),
                1 => (0.1, f32::INFINITY),
                2 => (0.0, 0.8),
                3 => (1e-4, 2.0),
                _ => (0.0, f32::MAX),
            };
            Ray { origin, direction, tnear, tfar }
        })
        .collect()
}

/// Rays from one eye through a grid on an image plane: what a 16x16 tile of a camera makes.
fn camera_rays(rng: &mut Pcg32, n: usize, eye: Vec3, mixed_signs: bool) -> Vec<Ray> {
    let side = (n as f32).sqrt().ceil() as usize;
    let centre = if mixed_signs { Vec3::ZERO } else { rng.vec3(-0.5, 0.5) };
    let fwd = (centre - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    // A wide field of view straddling the forward axis gives both signs on the image-plane axes.
    let fov = if mixed_signs { 1.5 } else { 0.05 };
    (0..n)
        .map(|i| {
            let (x, y) = ((i % side) as f32 / side as f32 - 0.5, (i / side) as f32 / side as f32 - 0.5);
            Ray { origin: eye, direction: fwd + right * x * fov + up * y * fov, tnear: 0.0, tfar: f32::INFINITY }
        })
        .collect()
}

fn same(a: Hit, b: Hit) -> bool {
    a.t.to_bits() == b.t.to_bits() && a.prim == b.prim
}

/// Checks both kernels against brute force on `rays` and returns how many hit.
fn check_brute_force(tris: &[[Vec3; 3]], bvh: &Bvh, rays: &[Ray], test: TriangleTest) -> usize {
    let mut hits = 0;
    for (i, r) in rays.iter().enumerate() {
        let want = brute_force_intersect(tris, r, test);
        let got = bvh.intersect_with(r, test.into(), None);
        assert!(same(got, want), "ray {i} {r:?}: bvh {got:?}, brute force {want:?}");
        let occ = brute_force_occluded(tris, r, test);
        assert_eq!(bvh.occluded_with(r, test.into(), None), occ, "ray {i} {r:?}: occlusion");
        assert_eq!(occ, want.is_hit(), "ray {i}: any-hit and closest-hit disagree");
        hits += want.is_hit() as usize;
    }
    hits
}

/// Packet kernels against the single-ray ones, ray for ray, at every packet size.
fn check_packets(bvh: &Bvh, rays: &[Ray], test: TriangleTest) {
    let soa = RaySoa::new(rays);
    let single: Vec<Hit> = rays.iter().map(|r| bvh.intersect_with(r, test.into(), None)).collect();
    let single_occ: Vec<bool> = rays.iter().map(|r| bvh.occluded_with(r, test.into(), None)).collect();
    for size in [1, 3, 4, 16, 64, 256] {
        let mut s = 0;
        while s < rays.len() {
            let e = (s + size).min(rays.len());
            let mut t = vec![0.0; e - s];
            let mut p = vec![0; e - s];
            bvh.intersect_packet_with(soa.packet(s..e), &mut t, &mut p, test.into(), None);
            let mut occ = vec![false; e - s];
            bvh.occluded_packet_with(soa.packet(s..e), &mut occ, test.into(), None);
            for i in s..e {
                let got = Hit { t: t[i - s], prim: p[i - s] };
                assert!(
                    same(got, single[i]),
                    "size {size} ray {i} {:?}: packet {got:?}, single {:?}",
                    rays[i],
                    single[i]
                );
                assert_eq!(occ[i - s], single_occ[i], "size {size} ray {i} {:?}: packet occlusion", rays[i]);
            }
            s = e;
        }
    }
}

#[test]
fn soups_agree_with_brute_force() {
    let mut rng = Pcg32::new(1);
    for (n, degenerate) in [(1, false), (2, false), (7, true), (50, false), (300, true), (3000, true)] {
        let tris = soup(&mut rng, n, degenerate);
        let bvh = Bvh::build(&tris);
        let st = bvh.stats();
        assert_eq!(st.triangles, n);
        assert_eq!(st.degenerate, tris.iter().filter(|t| is_degenerate(t)).count());
        if degenerate && n >= 7 {
            assert!(st.degenerate > 0);
        }
        let rays = random_rays(&mut rng, 600, 1.0);
        for test in [TriangleTest::Watertight, TriangleTest::MollerTrumbore] {
            let hits = check_brute_force(&tris, &bvh, &rays, test);
            // The larger soups are dense enough that a kernel hitting nothing would not pass silently.
            assert!(n < 300 || hits > rays.len() / 10, "{n} triangles: only {hits} hits");
        }
    }
}

#[test]
fn packets_agree_with_single_rays() {
    let mut rng = Pcg32::new(2);
    let tris = soup(&mut rng, 4000, true);
    let bvh = Bvh::build(&tris);
    let mut rays = Vec::new();
    for k in 0..4 {
        let eye = rng.direction() * 3.0;
        rays.extend(camera_rays(&mut rng, 256, eye, k % 2 == 1));
    }
    rays.extend(random_rays(&mut rng, 1024, 1.0));
    // Incoherent and coherent rays interleaved: packets that mix both.
    let mixed: Vec<Ray> = (0..512).map(|i| if i % 2 == 0 { rays[i / 2] } else { rays[1024 + i / 2] }).collect();
    rays.extend(mixed);
    for test in [TriangleTest::Watertight, TriangleTest::MollerTrumbore] {
        check_packets(&bvh, &rays, test);
    }
    // A sample against brute force too, so packet == single is not agreement in a shared mistake.
    check_brute_force(&tris, &bvh, &rays[..1024], TriangleTest::Watertight);
}

#[test]
fn axis_parallel_rays_and_signed_zeros() {
    let tris = grid_boxes();
    let bvh = Bvh::build(&tris);
    let mut rays = Vec::new();
    let coords = [-1.0, -0.75, -0.5, 0.0, 0.25, 0.5, 1.0];
    for &a in &coords {
        for &b in &coords {
            for &h in &[0.0f32, 0.25, 0.5, 1.0] {
                for d in [
                    Vec3::new(0.0, -1.0, 0.0),
                    Vec3::new(-0.0, -1.0, 0.0),
                    Vec3::new(0.0, -1.0, -0.0),
                    Vec3::new(1.0, 0.0, 0.0),
                    Vec3::new(-1.0, -0.0, 0.0),
                    Vec3::new(1.0, -0.0, -0.0),
                    Vec3::new(0.0, 0.0, 1.0),
                    Vec3::new(-0.0, 0.0, -1.0),
                    Vec3::new(1.0, -1.0, 0.0),
                    Vec3::new(-0.0, -1.0, 1.0),
                ] {
                    // Origins on the grid lines and planes: slab distances 0 * inf = NaN.
                    rays.push(Ray { origin: Vec3::new(a, h, b), direction: d, tnear: 0.0, tfar: f32::INFINITY });
                    rays.push(Ray { origin: Vec3::new(a - 3.0, h, b), direction: d, tnear: 0.0, tfar: 10.0 });
                }
            }
        }
    }
    check_brute_force(&tris, &bvh, &rays, TriangleTest::Watertight);
    check_packets(&bvh, &rays, TriangleTest::Watertight);
    // A ray straight down onto the floor through a grid vertex shared by up to six triangles must hit.
    for &a in &coords[..6] {
        let r = Ray { origin: Vec3::new(a, 1.0, a), direction: Vec3::new(-0.0, -1.0, 0.0), tnear: 0.0, tfar: 5.0 };
        assert!(bvh.intersect(&r).is_hit(), "{r:?} slipped through the floor");
    }
}

/// A closed, finely tessellated sphere: rays from inside must hit, including those aimed exactly at vertices.
#[test]
fn watertight_on_a_closed_mesh() {
    let (nu, nv) = (48, 24);
    let p = |i: usize, j: usize| {
        let (th, ph) = (i as f32 / nu as f32 * std::f32::consts::TAU, j as f32 / nv as f32 * std::f32::consts::PI);
        if j == 0 {
            Vec3::Y
        } else if j == nv {
            -Vec3::Y
        } else {
            Vec3::new(ph.sin() * th.cos(), ph.cos(), ph.sin() * th.sin())
        }
    };
    let mut tris = Vec::new();
    let mut verts = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (p(i, j), p((i + 1) % nu, j), p((i + 1) % nu, j + 1), p(i, j + 1));
            if j != 0 {
                tris.push([a, b, c]);
            }
            if j != nv - 1 {
                tris.push([a, c, d]);
            }
            verts.push(a);
        }
    }
    let bvh = Bvh::build(&tris);
    let mut rng = Pcg32::new(3);
    let mut rays = Vec::new();
    for k in 0..20_000 {
        let origin = rng.vec3(-0.3, 0.3);
        let target = if k % 4 == 0 { verts[rng.below(verts.len() as u32) as usize] } else { rng.direction() };
        rays.push(Ray { origin, direction: target - origin, tnear: 0.0, tfar: f32::INFINITY });
    }
    for r in &rays {
        assert!(bvh.intersect(r).is_hit(), "{r:?} escaped the closed sphere");
        assert!(bvh.occluded(r), "{r:?} escaped the closed sphere (any hit)");
    }
    check_packets(&bvh, &rays[..4096], TriangleTest::Watertight);
}

#[test]
fn nan_and_degenerate_rays_do_not_panic() {
    let mut rng = Pcg32::new(4);
    let tris = soup(&mut rng, 500, true);
    let bvh = Bvh::build(&tris);
    let nan = f32::NAN;
    let inf = f32::INFINITY;
    let rays = [
        Ray { origin: Vec3::new(nan, 0.0, 0.0), direction: Vec3::X, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(nan, nan, nan), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::ZERO, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(-0.0, 0.0, -0.0), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: nan, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: 0.0, tfar: nan },
        Ray { origin: Vec3::splat(inf), direction: -Vec3::ONE, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(inf, 1.0, 0.0), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::splat(1e30), direction: Vec3::splat(-1e-30), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: 5.0, tfar: 1.0 },
    ];
    for r in &rays {
        let h = bvh.intersect(r);
        assert_eq!(bvh.occluded(r), h.is_hit(), "{r:?}");
        assert!(same(h, brute_force_intersect(&tris, r, TriangleTest::Watertight)), "{r:?}");
    }
    // The NaN ones hit nothing.
    for r in &rays[..2].iter().chain(&rays[4..6]).copied().collect::<Vec<_>>() {
        assert!(!bvh.intersect(r).is_hit(), "{r:?} hit");
    }
    check_packets(&bvh, &rays, TriangleTest::Watertight);
    // Packets of NaN rays mixed with good ones.
    let mut mixed = random_rays(&mut rng, 64, 1.0);
    for (i, r) in rays.iter().enumerate() {
        mixed[i * 6] = *r;
    }
    check_packets(&bvh, &mixed, TriangleTest::Watertight);
}

#[test]
fn empty_and_all_degenerate_scenes_hit_nothing() {
    let ray = Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: 0.0, tfar: f32::INFINITY };
    let degenerate = vec![[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]; 10];
    for tris in [Vec::new(), degenerate] {
        let bvh = Bvh::build(&tris);
        assert!(bvh.is_empty());
        assert_eq!(bvh.intersect(&ray), Hit::NONE);
        assert!(!bvh.occluded(&ray));
        let soa = RaySoa::new(&[ray; 5]);
        let (mut t, mut p, mut o) = ([0.0; 5], [0; 5], [true; 5]);
        bvh.intersect_packet(soa.packet(0..5), &mut t, &mut p);
        bvh.occluded_packet(soa.packet(0..5), &mut o);
        assert!(t.iter().all(|t| *t == f32::INFINITY) && p.iter().all(|p| *p == Hit::MISS) && o.iter().all(|o| !o));
        assert_eq!(bvh.stats().nodes, 0);
    }
}

#[test]
fn packets_longer_than_max_are_split() {
    let mut rng = Pcg32::new(5);
    let tris = soup(&mut rng, 1000, false);
    let bvh = Bvh::build(&tris);
    let rays = random_rays(&mut rng, MAX_PACKET * 2 + 17, 1.0);
    let soa = RaySoa::new(&rays);
    let n = rays.len();
    let (mut t, mut p) = (vec![0.0; n], vec![0; n]);
    bvh.intersect_packet(soa.packet(0..n), &mut t, &mut p);
    for (i, r) in rays.iter().enumerate() {
        assert!(same(Hit { t: t[i], prim: p[i] }, bvh.intersect(r)));
    }
}

#[test]
fn build_is_deterministic_across_thread_counts() {
    let mut rng = Pcg32::new(6);
    // Large enough for the parallel paths (subtrees and top-level reductions).
    let tris = soup(&mut rng, 150_000, true);
    let build =
        |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| Bvh::build(&tris));
    let (a, b) = (build(1), build(3));
    let (sa, sb) = (a.stats(), b.stats());
    assert_eq!((sa.nodes, sa.leaves, sa.max_depth, sa.degenerate), (sb.nodes, sb.leaves, sb.max_depth, sb.degenerate));
    for i in 0..=sa.nodes as u32 {
        assert_eq!(a.node(i), b.node(i), "node {i}");
    }
    let rays = random_rays(&mut rng, 2000, 1.0);
    for r in &rays {
        assert!(same(a.intersect(r), b.intersect(r)));
    }
}

#[test]
fn many_coincident_triangles_stay_within_the_depth_limit() {
    // Identical centroids cannot be binned; a geometric series defeats SAH balance. Both must still build and trace.
    let mut tris = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 1000];
    for k in 0..200 {
        let s = 0.9f32.powi(k);
        tris.push([Vec3::splat(s), Vec3::splat(s) + Vec3::X * s * 0.1, Vec3::splat(s) + Vec3::Z * s * 0.1]);
    }
    let bvh = Bvh::build(&tris);
    assert!(bvh.stats().max_depth < 64);
    let ray = Ray { origin: Vec3::new(0.2, 0.2, -1.0), direction: Vec3::Z, tnear: 0.0, tfar: f32::INFINITY };
    let h = bvh.intersect(&ray);
    // All 1000 copies tie at the same t: the lowest index wins.
    assert_eq!(h.prim, 0);
    assert!(same(h, brute_force_intersect(&tris, &ray, TriangleTest::Watertight)));
    let mut rng = Pcg32::new(7);
    check_brute_force(&tris, &bvh, &random_rays(&mut rng, 300, 1.0), TriangleTest::Watertight);
}

#[test]
fn counted_kernels_give_the_same_answers() {
    let mut rng = Pcg32::new(8);
    let tris = soup(&mut rng, 2000, false);
    let bvh = Bvh::build(&tris);
    let rays = camera_rays(&mut rng, 64, Vec3::new(0.0, 0.0, -3.0), false);
    let mut c = TraversalCounters::default();
    for r in &rays {
        assert!(same(bvh.intersect_counted(r, &mut c), bvh.intersect(r)));
        assert_eq!(bvh.occluded_counted(r, &mut c), bvh.occluded(r));
    }
    let soa = RaySoa::new(&rays);
    let mut pc = TraversalCounters::default();
    let (mut t, mut p, mut o) = ([0.0; 64], [0; 64], [false; 64]);
    bvh.intersect_packet_counted(soa.packet(0..64), &mut t, &mut p, &mut pc);
    bvh.occluded_packet_counted(soa.packet(0..64), &mut o, &mut pc);
    for i in 0..64 {
        assert!(same(Hit { t: t[i], prim: p[i] }, bvh.intersect(&rays[i])));
        assert_eq!(o[i], bvh.occluded(&rays[i]));
    }
}

/// A hand-countable tree: two coincident copies of a triangle at z = 0 (one leaf: identical boxes and centroids
/// cannot be split) and a third triangle under them at z = -5 (the other leaf). Root, two leaves.
fn stacked_leaves() -> Bvh {
    let tri = |z: f32| [Vec3::new(0.0, 0.0, z), Vec3::new(1.0, 0.0, z), Vec3::new(0.0, 1.0, z)];
    let bvh = Bvh::build(&[tri(0.0), tri(0.0), tri(-5.0)]);
    let st = bvh.stats();
    assert_eq!((st.nodes, st.leaves, st.max_depth), (3, 2, 1), "the tree the counts below assume");
    bvh
}

fn down(x: f32, y: f32) -> Ray {
    Ray { origin: Vec3::new(x, y, 1.0), direction: Vec3::new(0.0, 0.0, -1.0), tnear: 0.0, tfar: f32::INFINITY }
}

fn up(x: f32, y: f32, z: f32) -> Ray {
    Ray { origin: Vec3::new(x, y, z), direction: Vec3::Z, tnear: 0.0, tfar: f32::INFINITY }
}

/// Exact work counts of the single-ray kernels, counted by hand: one box test for the root, two for the children
/// of an interior node, one triangle test per triangle of a visited leaf (any-hit stops at its first hit); the
/// farther child is culled on pop when a hit lies before its entry.
#[test]
fn single_ray_counters_are_exact() {
    let bvh = stacked_leaves();
    // (ray, closest-hit (box, triangle) tests, any-hit (box, triangle) tests, the closest hit)
    let cases = [
        // Down onto the pair: both copies tested (the lower index wins the tie), the leaf below culled.
        (down(0.25, 0.25), (3, 2), (3, 1), Hit { t: 1.0, prim: 0 }),
        // Up from below: the single triangle first, the pair culled.
        (up(0.25, 0.25, -6.0), (3, 1), (3, 1), Hit { t: 1.0, prim: 2 }),
        // Inside both leaves' boxes but outside the triangles: everything tested, nothing hit.
        (down(0.9, 0.9), (3, 3), (3, 3), Hit::NONE),
        // Up and away from above: the root box is behind the ray.
        (up(0.25, 0.25, 1.0), (1, 0), (1, 0), Hit::NONE),
        // Stopped short by tfar: the root box lies beyond the interval.
        (Ray { tfar: 0.5, ..down(0.25, 0.25) }, (1, 0), (1, 0), Hit::NONE),
    ];
    for (ray, closest, any, hit) in cases {
        let mut c = TraversalCounters::default();
        assert_eq!(bvh.intersect_counted(&ray, &mut c), hit, "{ray:?}");
        assert_eq!((c.box_tests, c.prim_tests, c.packet_nodes, c.active_lanes), (closest.0, closest.1, 0, 0));
        let mut c = TraversalCounters::default();
        assert_eq!(bvh.occluded_counted(&ray, &mut c), hit.is_hit(), "{ray:?}");
        assert_eq!((c.box_tests, c.prim_tests, c.packet_nodes, c.active_lanes), (any.0, any.1, 0, 0), "{ray:?}");
    }
}

/// Exact work counts of the packet kernels on the same tree, counted by hand. A packet pops a node with its first
/// active ray (`active_lanes` adds the rays from it on that are still open); the first-hit test costs one box test,
/// and when it fails each later open ray is tested in turn. A leaf tests each triangle against every open ray of
/// every group of four from the first active ray's; in a packet of mixed direction signs each later group first
/// tests the leaf's box ray by ray, and is skipped if none hits.
#[test]
fn packet_counters_are_exact() {
    let bvh = stacked_leaves();
    let four_down = [down(0.1, 0.1), down(0.2, 0.1), down(0.1, 0.2), down(0.3, 0.3)];
    let four_up = [up(0.1, 0.1, 1.0), up(0.2, 0.1, 1.0), up(0.1, 0.2, 1.0), up(0.3, 0.3, 1.0)];
    let mixed: Vec<Ray> = four_down.iter().chain(&four_up).copied().collect();
    // (rays, closest-hit counters, any-hit counters), counters as (box, triangle, nodes, active lanes).
    let cases: [(&[Ray], _, _); 2] = [
        // Coherent, all onto the pair. Closest: root (1 box test), the pair (1; 2 triangles x 4 rays), the leaf
        // below (its first ray culled by its hit, then the other 3 one by one): 6 box tests, 8 triangle tests,
        // 3 nodes with 4 rays each. Any-hit: the first copy hits all four, the packet is done: 2 nodes.
        (&four_down, (6, 8, 3, 12), (2, 4, 2, 8)),
        // Mixed signs: four down onto the pair, four up and away. Closest: root (1), the pair (1 by the first
        // ray; 2 x 4 triangle tests for the first group; 4 box tests, all missing, skip the second group), the
        // leaf below (1 + 7 box tests, all failing): 14 box tests, 8 triangle tests, 3 nodes x 8 rays. Any-hit:
        // root (1), the pair (1; the first copy hits all of group one, 4 triangle tests; group two: 4 box
        // tests), the leaf below with only the four up rays open (4 box tests): 10, 4, 3 nodes, 8 + 8 + 4 rays.
        (&mixed, (14, 8, 3, 24), (10, 4, 3, 20)),
    ];
    for (rays, closest, any) in cases {
        let soa = RaySoa::new(rays);
        let n = rays.len();
        let (mut t, mut p, mut o) = (vec![0.0; n], vec![0; n], vec![false; n]);
        let mut c = TraversalCounters::default();
        bvh.intersect_packet_counted(soa.packet(0..n), &mut t, &mut p, &mut c);
        assert_eq!((c.box_tests, c.prim_tests, c.packet_nodes, c.active_lanes), closest, "{n} rays, closest");
        let mut c = TraversalCounters::default();
        bvh.occluded_packet_counted(soa.packet(0..n), &mut o, &mut c);
        assert_eq!((c.box_tests, c.prim_tests, c.packet_nodes, c.active_lanes), any, "{n} rays, any hit");
        for (i, r) in rays.iter().enumerate() {
            assert!(same(Hit { t: t[i], prim: p[i] }, bvh.intersect(r)), "{r:?}");
            assert_eq!(o[i], bvh.occluded(r), "{r:?}");
        }
    }
}

/// A camera far from a small object must not pay for its distance: with the same framing (field of view scaled
/// with distance), triangle and box tests per ray stay what they are up close. Culling slack sized by the
/// origin's magnitude once made the 5,000-unit view nearly brute force (100 times the tests).
#[test]
fn a_far_camera_costs_what_a_near_one_does() {
    let g = raystream::scene::shapes::icosphere(Vec3::ZERO, 0.1, 3);
    let bvh = Bvh::build(&g.triangles());
    let per_ray = |distance: f32| {
        let eye = Vec3::new(0.013, -0.007, distance);
        let half = 0.12 / distance;
        let mut c = TraversalCounters::default();
        let mut hits = 0;
        for i in 0..32 {
            for j in 0..32 {
                let (x, y) = ((i as f32 + 0.5) / 16.0 - 1.0, (j as f32 + 0.5) / 16.0 - 1.0);
                let r = Ray {
                    origin: eye,
                    direction: Vec3::new(x * half, y * half, -1.0),
                    tnear: 0.0,
                    tfar: f32::INFINITY,
                };
                hits += bvh.intersect_counted(&r, &mut c).is_hit() as u32;
            }
        }
        (c.box_tests as f64 / 1024.0, c.prim_tests as f64 / 1024.0, hits)
    };
    let near = per_ray(5.0);
    for distance in [50.0, 500.0, 5000.0] {
        let far = per_ray(distance);
        assert!(
            far.0 <= 1.25 * near.0 && far.1 <= 1.25 * near.1,
            "from {distance}: {:.1} box and {:.1} triangle tests per ray, {:.1} and {:.1} from 5",
            far.0,
            far.1,
            near.0,
            near.1
        );
        assert!(far.2.abs_diff(near.2) <= 8, "from {distance}: {} hits, {} from 5", far.2, near.2);
    }
}

/// Loads an OBJ's triangles in face order (fan triangulation).
fn load_obj(path: &Path) -> Vec<[Vec3; 3]> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj(path, &opts).expect("loading the OBJ");
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let v = |i: u32| Vec3::new(p[3 * i as usize], p[3 * i as usize + 1], p[3 * i as usize + 2]);
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push([v(f[0]), v(f[1]), v(f[2])]);
        }
    }
    tris
}

#[test]
fn bunny_agrees_with_brute_force() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/bunny/bunny.obj");
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let tris = load_obj(&path);
    let bvh = Bvh::build(&tris);
    let (lo, hi) = tris.iter().flatten().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
    let (c, r) = ((lo + hi) * 0.5, (hi - lo).max_element());
    let mut rng = Pcg32::new(9);
    // Camera-like rays aimed at the bunny from around it, and random ones from inside its box.
    let mut rays = Vec::new();
    for _ in 0..16 {
        let eye = c + rng.direction() * 2.0 * r;
        let fwd = (c - eye).normalize();
        let right = fwd.cross(Vec3::Y).normalize();
        let up = right.cross(fwd);
        for i in 0..256 {
            let (x, y) = ((i % 16) as f32 / 16.0 - 0.5, (i / 16) as f32 / 16.0 - 0.5);
            rays.push(Ray {
                origin: eye,
                direction: fwd + (right * x + up * y) * 0.6,
                tnear: 0.0,
                tfar: f32::INFINITY,
            });
        }
    }
    for _ in 0..1024 {
        rays.push(Ray {
            origin: c + rng.vec3(-0.5, 0.5) * r,
            direction: rng.direction(),
            tnear: 0.0,
            tfar: f32::INFINITY,
        });
    }
    let sample: Vec<Ray> = rays.iter().step_by(2).copied().collect();
    check_brute_force(&tris, &bvh, &sample, TriangleTest::Watertight);
    check_packets(&bvh, &rays, TriangleTest::Watertight);
}
