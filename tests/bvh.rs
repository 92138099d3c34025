//! BVH kernels against brute force, and against each other, on random soups and the bunny, on trees of every
//! build quality; what the build makes (determinism, references, SAH cost).

use glam::Vec3;
use raystream::bvh::{
    brute_force_intersect, brute_force_occluded, is_degenerate, BuildQuality, Bvh, Node, TraversalCounters,
    TriangleTest,
};
use raystream::ray::{Hit, Ray, RaySoa, MAX_PACKET};
use std::path::Path;

#[path = "common/random.rs"]
mod random;
use random::{camera_rays, grid_boxes, grid_rays, load_obj, random_rays, soup, Pcg32, GRID_COORDS};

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
        let rays = random_rays(&mut rng, 600, 1.0);
        for quality in BuildQuality::ALL {
            let bvh = Bvh::build_with(&tris, quality);
            let st = bvh.stats();
            assert_eq!((st.triangles, st.quality), (n, quality));
            assert_eq!(st.degenerate, tris.iter().filter(|t| is_degenerate(t)).count());
            if degenerate && n >= 7 {
                assert!(st.degenerate > 0);
            }
            for test in [TriangleTest::Watertight, TriangleTest::MollerTrumbore] {
                let hits = check_brute_force(&tris, &bvh, &rays, test);
                // The larger soups are dense enough that a kernel hitting nothing would not pass silently.
                assert!(n < 300 || hits > rays.len() / 10, "{n} triangles, {quality}: only {hits} hits");
            }
        }
    }
}

#[test]
fn packets_agree_with_single_rays() {
    let mut rng = Pcg32::new(2);
    let tris = soup(&mut rng, 4000, true);
    let mut rays = Vec::new();
    for k in 0..4 {
        let eye = rng.direction() * 3.0;
        rays.extend(camera_rays(&mut rng, 256, eye, k % 2 == 1));
    }
    rays.extend(random_rays(&mut rng, 1024, 1.0));
    // Incoherent and coherent rays interleaved: packets that mix both.
    let mixed: Vec<Ray> = (0..512).map(|i| if i % 2 == 0 { rays[i / 2] } else { rays[1024 + i / 2] }).collect();
    rays.extend(mixed);
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        for test in [TriangleTest::Watertight, TriangleTest::MollerTrumbore] {
            check_packets(&bvh, &rays, test);
        }
        // A sample against brute force too, so packet == single is not agreement in a shared mistake.
        check_brute_force(&tris, &bvh, &rays[..1024], TriangleTest::Watertight);
    }
}

#[test]
fn axis_parallel_rays_and_signed_zeros() {
    let tris = grid_boxes();
    let rays = grid_rays();
    // Spatial splits cut the grid's faces exactly on its own lines: the clipped boxes must still hold them.
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        check_brute_force(&tris, &bvh, &rays, TriangleTest::Watertight);
        check_packets(&bvh, &rays, TriangleTest::Watertight);
        // A ray straight down onto the floor through a grid vertex shared by up to six triangles must hit.
        for &a in &GRID_COORDS[..6] {
            let r = Ray { origin: Vec3::new(a, 1.0, a), direction: Vec3::new(-0.0, -1.0, 0.0), tnear: 0.0, tfar: 5.0 };
            assert!(bvh.intersect(&r).is_hit(), "{quality}: {r:?} slipped through the floor");
        }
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
    let mut rng = Pcg32::new(3);
    let mut rays = Vec::new();
    for k in 0..20_000 {
        let origin = rng.vec3(-0.3, 0.3);
        let target = if k % 4 == 0 { verts[rng.below(verts.len() as u32) as usize] } else { rng.direction() };
        rays.push(Ray { origin, direction: target - origin, tnear: 0.0, tfar: f32::INFINITY });
    }
    // Spatial splits must not open a crack between the clipped parts of one triangle.
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        for r in &rays {
            assert!(bvh.intersect(r).is_hit(), "{quality}: {r:?} escaped the closed sphere");
            assert!(bvh.occluded(r), "{quality}: {r:?} escaped the closed sphere (any hit)");
        }
        check_packets(&bvh, &rays[..4096], TriangleTest::Watertight);
    }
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

/// Everything the build makes except its time: nodes, the triangles of every leaf, and the statistics.
fn same_tree(a: &Bvh, b: &Bvh) -> Result<(), String> {
    let (sa, sb) = (a.stats(), b.stats());
    let strip = |s: &raystream::bvh::BuildStats| raystream::bvh::BuildStats { build_time: Default::default(), ..*s };
    if strip(sa) != strip(sb) {
        return Err(format!("stats differ: {sa:?} / {sb:?}"));
    }
    for i in 0..=sa.nodes as u32 {
        let (na, nb) = (a.node(i), b.node(i));
        if na != nb {
            return Err(format!("node {i}: {na:?} / {nb:?}"));
        }
        if !a.leaf_triangles(na).eq(b.leaf_triangles(nb)) {
            return Err(format!("node {i}: the leaf's triangles differ"));
        }
    }
    Ok(())
}

#[test]
fn build_is_deterministic_across_thread_counts() {
    let mut rng = Pcg32::new(6);
    // Large enough for the parallel paths (subtrees and top-level reductions, spatial binning included).
    let tris = soup(&mut rng, 150_000, true);
    let rays = random_rays(&mut rng, 2000, 1.0);
    for quality in BuildQuality::ALL {
        let build = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| Bvh::build_with(&tris, quality))
        };
        let one = build(1);
        if quality == BuildQuality::High {
            assert!(one.stats().references > one.stats().triangles - one.stats().degenerate, "no spatial split made");
        }
        for threads in [2, 4] {
            let other = build(threads);
            if let Err(e) = same_tree(&one, &other) {
                panic!("{quality}, 1 and {threads} threads: {e}");
            }
            for r in &rays {
                assert!(same(one.intersect(r), other.intersect(r)));
            }
        }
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
    let mut rng = Pcg32::new(7);
    let rays = random_rays(&mut rng, 300, 1.0);
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        assert!(bvh.stats().max_depth < 64, "{quality}");
        let ray = Ray { origin: Vec3::new(0.2, 0.2, -1.0), direction: Vec3::Z, tnear: 0.0, tfar: f32::INFINITY };
        let h = bvh.intersect(&ray);
        // All 1000 copies tie at the same t: the lowest index wins.
        assert_eq!(h.prim, 0, "{quality}");
        assert!(same(h, brute_force_intersect(&tris, &ray, TriangleTest::Watertight)));
        check_brute_force(&tris, &bvh, &rays, TriangleTest::Watertight);
    }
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
/// cannot be split) and a third triangle under them at z = -5 (the other leaf). Root, two leaves. Built at
/// `Fast`, whose SAH counts every triangle: counted in blocks of four, the three would make one leaf.
fn stacked_leaves() -> Bvh {
    let tri = |z: f32| [Vec3::new(0.0, 0.0, z), Vec3::new(1.0, 0.0, z), Vec3::new(0.0, 1.0, z)];
    let bvh = Bvh::build_with(&[tri(0.0), tri(0.0), tri(-5.0)], BuildQuality::Fast);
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

#[test]
fn bunny_agrees_with_brute_force() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/bunny/bunny.obj");
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let tris = load_obj(&path);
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
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        check_brute_force(&tris, &bvh, &sample, TriangleTest::Watertight);
        check_packets(&bvh, &rays, TriangleTest::Watertight);
    }
}

/// Every node of `bvh` with its depth, root first.
fn nodes(bvh: &Bvh) -> Vec<(Node, usize)> {
    let mut out = Vec::new();
    if bvh.is_empty() {
        return out;
    }
    let mut stack = vec![(0u32, 0usize)];
    while let Some((i, d)) = stack.pop() {
        let n = *bvh.node(i);
        if !n.is_leaf() {
            stack.push((n.index, d + 1));
            stack.push((n.index + 1, d + 1));
        }
        out.push((n, d));
    }
    out
}

fn contains(outer: &Node, inner: &Node) -> bool {
    (0..3).all(|a| outer.min[a] <= inner.min[a] && inner.max[a] <= outer.max[a])
}

/// Long thin triangles across the whole box, the case spatial splits are for: their boxes overlap everything.
fn long_slivers(rng: &mut Pcg32, n: usize) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|_| {
            let (a, b) = (rng.vec3(-1.0, 1.0), rng.vec3(-1.0, 1.0));
            [a, b, b + rng.direction() * 0.01]
        })
        .collect()
}

/// What the tree references: every triangle that can be hit at least once, no other; exactly once without
/// spatial splits, and with them no more than 1.2 references per triangle over the tree. Boxes nest, and the
/// statistics count what is there, and every interior box is exactly its children's union.
#[test]
fn leaves_reference_every_triangle_within_the_replication_bound() {
    let mut rng = Pcg32::new(10);
    let mut tris = long_slivers(&mut rng, 3000);
    tris.extend(soup(&mut rng, 3000, true));
    let valid = tris.iter().filter(|t| !is_degenerate(t)).count();
    let rays = random_rays(&mut rng, 400, 1.0);
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        let st = *bvh.stats();
        let all = nodes(&bvh);
        let mut refs = vec![0usize; tris.len()];
        for (n, _) in all.iter().filter(|(n, _)| n.is_leaf()) {
            for id in bvh.leaf_triangles(n) {
                refs[id as usize] += 1;
            }
        }
        for (i, t) in tris.iter().enumerate() {
            assert_eq!(refs[i] == 0, is_degenerate(t), "{quality}: triangle {i} referenced {} times", refs[i]);
        }
        let total: usize = refs.iter().sum();
        assert_eq!(total, st.references, "{quality}");
        assert_eq!(st.triangles - st.degenerate, valid);
        if quality == BuildQuality::High {
            assert!(total > valid, "{quality}: slivers across the whole box, and no spatial split");
            assert!(total <= valid * 6 / 5, "{quality}: {total} references for {valid} triangles");
            assert!(st.replication() > 1.0 && st.replication() <= 1.2);
        } else {
            assert!(refs.iter().all(|&r| r <= 1), "{quality}: a triangle referenced twice");
            assert_eq!(st.replication(), 1.0);
        }
        assert_eq!(st.nodes, all.len(), "{quality}");
        assert_eq!(st.leaves, all.iter().filter(|(n, _)| n.is_leaf()).count(), "{quality}");
        assert_eq!(st.max_depth, all.iter().map(|&(_, d)| d).max().unwrap(), "{quality}");
        for (n, _) in all.iter().filter(|(n, _)| !n.is_leaf()) {
            let (a, b) = (bvh.node(n.index), bvh.node(n.index + 1));
            assert!(contains(n, a) && contains(n, b), "{quality}: a child's box sticks out of its parent's");
            // Tight, not only nested: a parent's box is its children's union bit for bit, spatial splits too (a
            // box wider than its contents would cost box tests the SAH does not see).
            let union = (
                (0..3).map(|k| a.min[k].min(b.min[k])).collect::<Vec<_>>(),
                (0..3).map(|k| a.max[k].max(b.max[k])).collect::<Vec<_>>(),
            );
            assert_eq!(
                (n.min.to_vec(), n.max.to_vec()),
                union,
                "{quality}: a parent's box is wider than its children's"
            );
        }
        check_brute_force(&tris, &bvh, &rays, TriangleTest::Watertight);
        check_packets(&bvh, &rays, TriangleTest::Watertight);
    }
}

/// What the conference room is full of: zero-area triangles (16% of its triangles), needles whose area is
/// tiny but not zero, axis-aligned faces lying exactly on the planes spatial splits cut at (multiples of 1/8 in
/// a box 2 wide), and long slivers crossing all of it.
#[test]
fn slivers_and_degenerate_triangles_at_every_quality() {
    let mut rng = Pcg32::new(11);
    let mut tris = Vec::new();
    for i in 0..2400 {
        let a = rng.vec3(-1.0, 1.0);
        let t = match i % 6 {
            // Zero area: a repeated corner, or three points on a line.
            0 => [a, a, rng.vec3(-1.0, 1.0)],
            1 => {
                let d = rng.direction();
                [a, a + d * 0.3, a + d * 0.7]
            }
            // A needle: two corners one ulp-scale step apart.
            2 => [a, a + Vec3::new(1e-6, 0.0, 0.0), a + rng.direction() * 0.5],
            // Axis-aligned faces on the 1/8 grid, in all three orientations.
            3 => {
                let q = |v: f32| (v * 8.0).round() / 8.0;
                let (x, y, z) = (q(a.x), q(a.y), q(a.z));
                match rng.below(3) {
                    0 => [Vec3::new(x, y, z), Vec3::new(x + 0.25, y, z), Vec3::new(x, y + 0.375, z)],
                    1 => [Vec3::new(x, y, z), Vec3::new(x, y + 0.25, z), Vec3::new(x, y, z + 0.5)],
                    _ => [Vec3::new(x, y, z), Vec3::new(x + 0.625, y, z), Vec3::new(x, y, z + 0.125)],
                }
            }
            // Long slivers.
            4 => {
                let b = rng.vec3(-1.0, 1.0);
                [a, b, b + rng.direction() * 0.002]
            }
            _ => [a, a + rng.direction() * 0.1, a + rng.direction() * 0.1],
        };
        tris.push(t);
    }
    let degenerate = tris.iter().filter(|t| is_degenerate(t)).count();
    assert!(degenerate * 100 >= 16 * tris.len(), "{degenerate} of {} degenerate", tris.len());
    let mut rays = random_rays(&mut rng, 1500, 1.0);
    // Axis-parallel rays along the grid planes the faces lie in.
    for k in 0..300 {
        let q = |v: f32| (v * 8.0).round() / 8.0;
        let o = rng.vec3(-1.0, 1.0);
        let (o, d) = match k % 3 {
            0 => (Vec3::new(q(o.x), q(o.y), -2.0), Vec3::Z),
            1 => (Vec3::new(-2.0, q(o.y), o.z), Vec3::X),
            _ => (Vec3::new(o.x, 2.0, q(o.z)), -Vec3::Y),
        };
        rays.push(Ray { origin: o, direction: d, tnear: 0.0, tfar: f32::INFINITY });
    }
    for quality in BuildQuality::ALL {
        let bvh = Bvh::build_with(&tris, quality);
        assert_eq!(bvh.stats().degenerate, degenerate);
        for test in [TriangleTest::Watertight, TriangleTest::MollerTrumbore] {
            let hits = check_brute_force(&tris, &bvh, &rays, test);
            assert!(hits > rays.len() / 4, "{quality}: only {hits} hits");
            check_packets(&bvh, &rays, test);
        }
    }
}

/// The SAH costs of trees small enough to cost by hand: two unit right triangles in the plane z = 0, ten apart
/// along x. The root box is 11 x 1 x 0 (half area 11), each triangle's 1 x 1 x 0 (half area 1).
#[test]
fn sah_cost_of_a_hand_made_tree() {
    let tri = |x: f32| [Vec3::new(x, 0.0, 0.0), Vec3::new(x + 1.0, 0.0, 0.0), Vec3::new(x, 1.0, 0.0)];
    let tris = [tri(0.0), tri(10.0)];
    let close = |a: f32, b: f64| (a as f64 - b).abs() < 1e-6;
    // Counted per triangle, a leaf of both costs 11 * 2 = 22 and the split 11 * 1 + 1 * 1 + 1 * 1 = 13: split.
    let fast = Bvh::build_with(&tris, BuildQuality::Fast);
    let s = fast.stats();
    assert_eq!((s.nodes, s.leaves), (3, 2));
    assert!(close(s.sah_cost, 13.0 / 11.0) && close(s.sah_block_cost, 13.0 / 11.0), "{s:?}");
    // Counted in blocks of four, the leaf of both costs 11 * 1 and the split still 13: one leaf, whose cost per
    // triangle is 11 * 2 / 11.
    for quality in [BuildQuality::Medium, BuildQuality::High] {
        let s = Bvh::build_with(&tris, quality).stats().to_owned();
        assert_eq!((s.nodes, s.leaves, s.references), (1, 1, 2), "{quality}");
        assert!(close(s.sah_cost, 2.0) && close(s.sah_block_cost, 1.0), "{quality}: {s:?}");
    }
    // Nothing to cost: no triangle, no tree.
    let empty = Bvh::build_with(&[], BuildQuality::High);
    assert_eq!((empty.stats().sah_cost, empty.stats().replication()), (0.0, 1.0));
}

/// The conference room (331,179 triangles, 16% of zero area) at every quality: the same answers as brute force
/// on a sample, and as each other on many camera and random rays.
#[test]
fn conference_room_at_every_quality() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/conference/conference.obj");
    if !path.exists() {
        eprintln!("skipping: {} not present", path.display());
        return;
    }
    let tris = load_obj(&path);
    let (lo, hi) = tris.iter().flatten().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
    let mut rng = Pcg32::new(12);
    // The view of ../shared/anchors/embree-rays, and rays between random points of the room.
    let (eye, at) = (Vec3::new(1500.0, 450.0, 500.0), Vec3::new(0.0, 100.0, -400.0));
    let fwd = (at - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let mut rays: Vec<Ray> = (0..8192)
        .map(|i| {
            let (x, y) = ((i % 128) as f32 / 128.0 - 0.5, (i / 128) as f32 / 64.0 - 0.5);
            Ray { origin: eye, direction: fwd + (right * x + up * y * 0.75) * 1.15, tnear: 0.0, tfar: f32::INFINITY }
        })
        .collect();
    for _ in 0..4096 {
        let a = lo + (hi - lo) * Vec3::new(rng.range(0.0, 1.0), rng.range(0.0, 1.0), rng.range(0.0, 1.0));
        rays.push(Ray { origin: a, direction: rng.direction(), tnear: 0.0, tfar: f32::INFINITY });
    }
    let reference = Bvh::build_with(&tris, BuildQuality::Fast);
    let want: Vec<Hit> = rays.iter().map(|r| reference.intersect(r)).collect();
    assert!(want.iter().filter(|h| h.is_hit()).count() > rays.len() * 3 / 4);
    for (i, r) in rays.iter().enumerate().step_by(256) {
        assert!(same(want[i], brute_force_intersect(&tris, r, TriangleTest::Watertight)), "ray {i}");
    }
    for quality in [BuildQuality::Medium, BuildQuality::High] {
        let bvh = Bvh::build_with(&tris, quality);
        assert_eq!(bvh.stats().degenerate, reference.stats().degenerate);
        for (i, r) in rays.iter().enumerate() {
            assert!(same(bvh.intersect(r), want[i]), "{quality}: ray {i} {r:?}");
            assert_eq!(bvh.occluded(r), want[i].is_hit(), "{quality}: ray {i} {r:?}");
        }
        check_packets(&bvh, &rays[..4096], TriangleTest::Watertight);
    }
}
