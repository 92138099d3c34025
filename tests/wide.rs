//! The wide BVHs (BVH4, BVH8) and their SIMD kernels, on every ISA path this machine has, against brute force and
//! the binary kernels, bit for bit: random soups, grids with faces in slab planes, the geometric hard cases, the
//! built-in scenes, and the real scenes of `../shared` when present. Exact work counts on hand-made trees.

#[path = "common/random.rs"]
mod random;

use glam::Vec3;
use random::*;
use raystream::bvh::{brute_force_intersect, brute_force_occluded, Bvh, Bvh4, Bvh8, TraversalCounters, TriangleTest};
use raystream::ray::{Hit, Ray};
use raystream::scene::shapes;
use raystream::simd::{Arch, Isa};
use std::path::Path;

/// A wide tree of either width.
enum Tree {
    W4(Bvh4),
    W8(Bvh8),
}

impl Tree {
    fn intersect(&self, r: &Ray) -> Hit {
        match self {
            Tree::W4(t) => t.intersect(r),
            Tree::W8(t) => t.intersect(r),
        }
    }
    fn occluded(&self, r: &Ray) -> bool {
        match self {
            Tree::W4(t) => t.occluded(r),
            Tree::W8(t) => t.occluded(r),
        }
    }
    fn intersect_counted(&self, r: &Ray, c: &mut TraversalCounters) -> Hit {
        match self {
            Tree::W4(t) => t.intersect_counted(r, c),
            Tree::W8(t) => t.intersect_counted(r, c),
        }
    }
    fn occluded_counted(&self, r: &Ray, c: &mut TraversalCounters) -> bool {
        match self {
            Tree::W4(t) => t.occluded_counted(r, c),
            Tree::W8(t) => t.occluded_counted(r, c),
        }
    }
    fn intersect_batch(&self, rays: &[Ray]) -> Vec<Hit> {
        let mut hits = vec![Hit::NONE; rays.len()];
        match self {
            Tree::W4(t) => t.intersect_batch(rays, &mut hits),
            Tree::W8(t) => t.intersect_batch(rays, &mut hits),
        }
        hits
    }
    fn occluded_batch(&self, rays: &[Ray]) -> Vec<bool> {
        let mut occ = vec![false; rays.len()];
        match self {
            Tree::W4(t) => t.occluded_batch(rays, &mut occ),
            Tree::W8(t) => t.occluded_batch(rays, &mut occ),
        }
        occ
    }
}

/// Every wide kernel this machine runs: both widths on every available ISA path, with a label.
fn wide_trees(bvh: &Bvh) -> Vec<(String, Tree)> {
    let mut out = Vec::new();
    for isa in Isa::available() {
        out.push((format!("bvh4/{isa}"), Tree::W4(Bvh4::from_bvh(bvh).with_isa(isa).unwrap())));
        out.push((format!("bvh8/{isa}"), Tree::W8(Bvh8::from_bvh(bvh).with_isa(isa).unwrap())));
    }
    out
}

fn same(a: Hit, b: Hit) -> bool {
    a.t.to_bits() == b.t.to_bits() && a.prim == b.prim
}

/// Checks every wide kernel (single-ray and batch calls) against `reference` and `reference_occ`, and returns how
/// many rays hit.
fn check_against(bvh: &Bvh, rays: &[Ray], reference: &[Hit], reference_occ: &[bool], label: &str) -> usize {
    for (name, tree) in wide_trees(bvh) {
        let batch = tree.intersect_batch(rays);
        let batch_occ = tree.occluded_batch(rays);
        for (i, r) in rays.iter().enumerate() {
            let got = tree.intersect(r);
            assert!(same(got, reference[i]), "{label}, {name}, ray {i} {r:?}: {got:?}, reference {:?}", reference[i]);
            assert!(same(batch[i], got), "{label}, {name}, ray {i} {r:?}: batch {:?}, single {got:?}", batch[i]);
            let occ = tree.occluded(r);
            assert_eq!(occ, reference_occ[i], "{label}, {name}, ray {i} {r:?}: occlusion");
            assert_eq!(batch_occ[i], occ, "{label}, {name}, ray {i} {r:?}: batch occlusion");
        }
    }
    reference.iter().filter(|h| h.is_hit()).count()
}

/// Every wide kernel against brute force (and the binary kernels against it too, so agreement is not a shared
/// mistake). Returns how many rays hit.
fn check_brute_force(tris: &[[Vec3; 3]], rays: &[Ray], label: &str) -> usize {
    let bvh = Bvh::build(tris);
    let reference: Vec<Hit> = rays.iter().map(|r| brute_force_intersect(tris, r, TriangleTest::Watertight)).collect();
    let occ: Vec<bool> = rays.iter().map(|r| brute_force_occluded(tris, r, TriangleTest::Watertight)).collect();
    for (i, r) in rays.iter().enumerate() {
        assert!(same(bvh.intersect(r), reference[i]), "{label}: binary kernel disagrees with brute force on {r:?}");
        assert_eq!(occ[i], reference[i].is_hit(), "{label}: brute-force any-hit and closest-hit disagree on {r:?}");
    }
    check_against(&bvh, rays, &reference, &occ, label)
}

/// Every wide kernel against the binary single-ray kernels, for scenes too large for brute force.
fn check_binary(bvh: &Bvh, rays: &[Ray], label: &str) -> usize {
    let reference: Vec<Hit> = rays.iter().map(|r| bvh.intersect(r)).collect();
    let occ: Vec<bool> = rays.iter().map(|r| bvh.occluded(r)).collect();
    check_against(bvh, rays, &reference, &occ, label)
}

#[test]
fn every_isa_path_is_tested() {
    let paths = Isa::available();
    assert_eq!(paths[0], Isa::Scalar);
    eprintln!("ISA paths under test: {paths:?} (best {})", Isa::best());
    for isa in Isa::ALL {
        let tree = Bvh8::from_bvh(&Bvh::build(&[])).with_isa(isa);
        assert_eq!(tree.is_ok(), paths.contains(&isa), "{isa}");
        if let Err(e) = tree {
            assert!(e.to_string().contains(isa.name()), "{e}");
        }
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512vl") {
        assert_eq!(Isa::best(), Isa::Avx512, "an AVX-512 machine must run the AVX-512 path");
    }
    assert_eq!(Arch::best().isa(), Isa::best());
}

#[test]
fn soups_agree_with_brute_force() {
    let mut rng = Pcg32::new(11);
    for (n, degenerate) in [(1, false), (2, false), (5, false), (7, true), (50, false), (300, true), (3000, true)] {
        let tris = soup(&mut rng, n, degenerate);
        let rays = random_rays(&mut rng, 500, 1.0);
        let hits = check_brute_force(&tris, &rays, &format!("soup of {n}"));
        assert!(n < 300 || hits > rays.len() / 10, "{n} triangles: only {hits} hits");
    }
}

#[test]
fn camera_rays_agree_with_brute_force() {
    let mut rng = Pcg32::new(12);
    let tris = soup(&mut rng, 4000, true);
    let mut rays = Vec::new();
    for k in 0..4 {
        let eye = rng.direction() * 3.0;
        rays.extend(camera_rays(&mut rng, 256, eye, k % 2 == 1));
    }
    let hits = check_brute_force(&tris, &rays, "camera rays");
    assert!(hits > rays.len() / 10, "only {hits} hits");
}

#[test]
fn grid_faces_in_slab_planes_and_signed_zeros() {
    let tris = grid_boxes();
    let rays = grid_rays();
    let hits = check_brute_force(&tris, &rays, "grid");
    assert!(hits > rays.len() / 4, "only {hits} hits");
}

fn ray(origin: Vec3, direction: Vec3) -> Ray {
    Ray { origin, direction, tnear: 0.0, tfar: f32::INFINITY }
}

/// `v` with each zero component given the sign of octant `o`'s bit for that axis.
fn signed_zeros(v: Vec3, o: u32) -> Vec3 {
    let z = |c: f32, bit: u32| if c == 0.0 && o >> bit & 1 == 1 { -0.0 } else { c };
    Vec3::new(z(v.x, 0), z(v.y, 1), z(v.z, 2))
}

/// Hard case: rays from inside closed meshes aimed exactly at shared vertices and edge midpoints must hit, in
/// every kernel, with brute force's answer.
#[test]
fn hard_case_watertight_closed_meshes() {
    for (label, g, inside) in [
        ("icosphere", shapes::icosphere(Vec3::new(0.3, -0.2, 0.1), 1.7, 3), Vec3::new(0.3, -0.2, 0.1)),
        ("icosphere, off-centre eye", shapes::icosphere(Vec3::ZERO, 1.0, 2), Vec3::new(0.21, -0.13, 0.37)),
        ("cuboid", shapes::cuboid(Vec3::new(1.0, 2.0, 3.0), Vec3::new(2.0, 0.5, 7.0)), Vec3::new(1.1, 2.05, 2.7)),
    ] {
        let tris = g.triangles();
        let mut targets: Vec<Vec3> = g.positions.clone();
        for t in &g.indices {
            for k in 0..3 {
                targets.push((g.positions[t[k] as usize] + g.positions[t[(k + 1) % 3] as usize]) * 0.5);
            }
        }
        let rays: Vec<Ray> = targets.iter().map(|&p| ray(inside, p - inside)).collect();
        let hits = check_brute_force(&tris, &rays, label);
        assert_eq!(hits, rays.len(), "{label}: rays from inside escaped");
    }
}

/// Hard case: axis-parallel rays and signed-zero directions and origins, at the faces, edges and corners of a box.
#[test]
fn hard_case_axis_parallel_and_signed_zero() {
    let tris = shapes::cuboid(Vec3::ZERO, Vec3::splat(2.0)).triangles();
    let mut must_hit = Vec::new();
    let mut any = Vec::new();
    for x in [-1.0f32, 0.0, 1.0] {
        for y in [-1.0f32, 0.0, 1.0] {
            for z in [-1.0f32, 0.0, 1.0] {
                let target = Vec3::new(x, y, z);
                if target == Vec3::ZERO {
                    continue;
                }
                for o in 0..8 {
                    must_hit.push(ray(signed_zeros(target * 3.0, o), signed_zeros(-2.0 * target, o)));
                    must_hit.push(ray(signed_zeros(Vec3::ZERO, o), signed_zeros(target, o)));
                    let along = Vec3::new(target.x, target.y, 3.0);
                    any.push(ray(signed_zeros(along, o), signed_zeros(Vec3::new(0.0, 0.0, -1.0), o)));
                    for eps in [-1e-6f32, 1e-6] {
                        any.push(ray(signed_zeros(Vec3::new(1.0 + eps, y * 0.5, -3.0), o), Vec3::Z));
                    }
                }
            }
        }
    }
    assert_eq!(check_brute_force(&tris, &must_hit, "box faces, edges, corners"), must_hit.len());
    check_brute_force(&tris, &any, "box boundary grazing");
}

/// Hard case: rays in the plane of a triangle (all edge functions and the determinant zero).
#[test]
fn hard_case_rays_in_the_triangle_plane() {
    let tris = vec![[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]];
    let mut rays = Vec::new();
    for o in 0..8 {
        for (org, dir) in [
            (Vec3::new(-3.0, 0.0, 0.0), Vec3::X),
            (Vec3::new(0.0, -3.0, 0.0), Vec3::Y),
            (Vec3::new(-3.0, -3.0, 0.0), Vec3::new(1.0, 1.0, 0.0)),
            (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.3, 0.0)),
            (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, 0.0, 0.0)),
        ] {
            rays.push(ray(signed_zeros(org, o), signed_zeros(dir, o)));
        }
    }
    check_brute_force(&tris, &rays, "in-plane rays");
}

/// Hard case: slivers down to the precision limit, zero-area and NaN triangles among them.
#[test]
fn hard_case_degenerate_and_slivers() {
    let mut tris = Vec::new();
    for k in 0..20 {
        let w = 10f32.powi(-k);
        tris.push([Vec3::new(-1.0, k as f32, 0.0), Vec3::new(1.0, k as f32, 0.0), Vec3::new(0.0, k as f32 + w, 0.0)]);
    }
    tris.push([Vec3::ZERO, Vec3::ZERO, Vec3::ONE]);
    tris.push([Vec3::ZERO, Vec3::ONE, Vec3::splat(2.0)]);
    tris.push([Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)]);
    let mut rays = Vec::new();
    for k in 0..20 {
        for dy in [0.0f32, 1e-8, 1e-6, 1e-3, 0.5] {
            rays.push(ray(Vec3::new(0.0, k as f32 + dy, 2.0), Vec3::new(0.0, 0.0, -1.0)));
            rays.push(ray(Vec3::new(0.3, k as f32 + dy, -2.0), Vec3::new(0.01, 0.0, 1.0)));
        }
    }
    rays.push(ray(Vec3::new(0.5, 0.5, 0.5) + Vec3::new(1.0, -1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0)));
    check_brute_force(&tris, &rays, "slivers");
}

/// Hard case: the same soup at scales 1e-4 and 1e6 and far from the origin; culling slack must scale with it.
#[test]
fn hard_case_scale_and_offset() {
    let mut rng = Pcg32::new(13);
    let base = soup(&mut rng, 600, false);
    let rays = random_rays(&mut rng, 300, 1.0);
    for (scale, offset) in [(1e-4f32, Vec3::ZERO), (1e6, Vec3::ZERO), (1.0, Vec3::new(1e5, -3e4, 7e4))] {
        let tris: Vec<[Vec3; 3]> = base.iter().map(|t| t.map(|v| v * scale + offset)).collect();
        let rays: Vec<Ray> =
            rays.iter().map(|r| Ray { origin: r.origin * scale + offset, direction: r.direction, ..*r }).collect();
        // Intervals are in units of the direction's length, so rescale them with the scene.
        let rays: Vec<Ray> = rays
            .iter()
            .map(|r| Ray {
                tnear: r.tnear * scale,
                tfar: if r.tfar.is_finite() { r.tfar * scale } else { r.tfar },
                ..*r
            })
            .collect();
        let hits = check_brute_force(&tris, &rays, &format!("scale {scale}, offset {offset}"));
        assert!(hits > 30, "scale {scale}: only {hits} hits");
    }
}

/// Hard case: NaN, infinite, zero and reversed rays give the reference answer (mostly misses) and do not panic.
#[test]
fn hard_case_nan_and_degenerate_rays() {
    let mut rng = Pcg32::new(14);
    let tris = soup(&mut rng, 500, true);
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let rays = [
        Ray { origin: Vec3::new(nan, 0.0, 0.0), direction: Vec3::X, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(nan, nan, nan), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::ZERO, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(-0.0, 0.0, -0.0), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: nan, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: 0.0, tfar: nan },
        Ray { origin: Vec3::splat(inf), direction: -Vec3::ONE, tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::new(inf, 1.0, 0.0), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::splat(inf), direction: Vec3::splat(inf), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::splat(1e30), direction: Vec3::splat(-1e-30), tnear: 0.0, tfar: inf },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: 5.0, tfar: 1.0 },
        Ray { origin: Vec3::ZERO, direction: Vec3::X, tnear: -inf, tfar: inf },
    ];
    check_brute_force(&tris, &rays, "NaN and degenerate rays");
}

#[test]
fn empty_and_all_degenerate_scenes_hit_nothing() {
    let r = ray(Vec3::ZERO, Vec3::X);
    for tris in [Vec::new(), vec![[Vec3::ZERO, Vec3::X, Vec3::X * 2.0]; 10]] {
        let bvh = Bvh::build(&tris);
        for (name, tree) in wide_trees(&bvh) {
            assert_eq!(tree.intersect(&r), Hit::NONE, "{name}");
            assert!(!tree.occluded(&r), "{name}");
            let mut c = TraversalCounters::default();
            tree.intersect_counted(&r, &mut c);
            tree.occluded_counted(&r, &mut c);
            assert_eq!(c, TraversalCounters::default(), "{name}: an empty tree does no work");
        }
        assert!(Bvh8::from_bvh(&bvh).is_empty());
    }
}

/// Ties: many coincident triangles (identical `t`) must resolve to the lowest index in every kernel, whatever
/// block and lane each copy lands in; a geometric series makes a deep, unbalanced tree.
#[test]
fn coincident_triangles_and_deep_trees() {
    let mut tris = vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 1000];
    for k in 0..200 {
        let s = 0.9f32.powi(k);
        tris.push([Vec3::splat(s), Vec3::splat(s) + Vec3::X * s * 0.1, Vec3::splat(s) + Vec3::Z * s * 0.1]);
    }
    // The copies again at higher indices, so the winner is not simply the first triangle of the first leaf.
    tris.extend(vec![[Vec3::ZERO, Vec3::X, Vec3::Y]; 50]);
    let r = Ray { origin: Vec3::new(0.2, 0.2, -1.0), direction: Vec3::Z, tnear: 0.0, tfar: f32::INFINITY };
    let mut rng = Pcg32::new(15);
    let mut rays = vec![r];
    rays.extend(random_rays(&mut rng, 300, 1.0));
    check_brute_force(&tris, &rays, "coincident triangles");
    let bvh = Bvh::build(&tris);
    for (name, tree) in wide_trees(&bvh) {
        assert_eq!(tree.intersect(&r).prim, 0, "{name}: the lowest index of a tie wins");
    }
    let w = Bvh8::from_bvh(&bvh);
    assert!(w.stats().max_depth <= bvh.stats().max_depth, "a wide level spans at least one binary level");
}

/// The built-in scenes (no files needed): the default scene's geometry with rays from its camera and from inside.
#[test]
fn built_in_scenes() {
    let scene = raystream::scene::default_scene();
    let tris = scene.geometry.triangles();
    let bvh = Bvh::build(&tris);
    let mut rng = Pcg32::new(16);
    let (lo, hi) = scene.geometry.bounds().expect("the default scene has geometry");
    let c = (lo + hi) * 0.5;
    let mut rays = camera_rays(&mut rng, 4096, scene.camera.eye, true);
    for r in &mut rays {
        // Aim the grid at the scene's centre, not at a random point.
        r.direction = (c - scene.camera.eye).normalize() + (r.direction - r.direction.dot(Vec3::Y) * Vec3::Y) * 0.3;
    }
    for _ in 0..2048 {
        rays.push(ray(lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()), rng.direction()));
    }
    let hits = check_binary(&bvh, &rays, "default scene");
    assert!(hits > rays.len() / 4, "only {hits} hits");
    let sample: Vec<Ray> = rays.iter().step_by(8).copied().collect();
    check_brute_force(&tris, &sample, "default scene, brute-force sample");
}

fn shared() -> Option<std::path::PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    p.join("scenes").exists().then_some(p)
}

/// Reads a ray file of the Embree harness (8 little-endian f32 per ray).
fn read_rays(path: &Path) -> Vec<Ray> {
    raystream::trace::read_rays(path).expect("reading the ray file")
}

/// The bunny and the conference room with the Embree harness's ray sets (every 16th ray), against the binary
/// kernels, and the bunny against brute force on a sample. Needs `../shared` (and `/work/rays` for the ray sets);
/// says so when absent. The embedded scenes above are what runs everywhere.
#[test]
fn real_scenes_when_present() {
    let Some(shared) = shared() else {
        eprintln!("NOT RUN: ../shared is absent; the real-scene checks need its bunny and conference room");
        return;
    };
    let bunny = load_obj(&shared.join("scenes/bunny/bunny.obj"));
    let bvh = Bvh::build(&bunny);
    let (lo, hi) =
        bunny.iter().flatten().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
    let (c, r) = ((lo + hi) * 0.5, (hi - lo).max_element());
    let mut rng = Pcg32::new(17);
    let mut rays = Vec::new();
    for _ in 0..8 {
        let eye = c + rng.direction() * 2.0 * r;
        let fwd = (c - eye).normalize();
        let right = fwd.cross(Vec3::Y).normalize();
        let up = right.cross(fwd);
        for i in 0..256 {
            let (x, y) = ((i % 16) as f32 / 16.0 - 0.5, (i / 16) as f32 / 16.0 - 0.5);
            rays.push(ray(eye, fwd + (right * x + up * y) * 0.6));
        }
    }
    for _ in 0..1024 {
        rays.push(ray(c + rng.vec3(-0.5, 0.5) * r, rng.direction()));
    }
    let hits = check_binary(&bvh, &rays, "bunny");
    assert!(hits > rays.len() / 4, "bunny: only {hits} hits");
    let sample: Vec<Ray> = rays.iter().step_by(16).copied().collect();
    check_brute_force(&bunny, &sample, "bunny, brute-force sample");

    let sets = Path::new("/work/rays");
    for (scene, obj) in [("conference", "scenes/conference/conference.obj"), ("bunny", "scenes/bunny/bunny.obj")] {
        let dir = sets.join(scene);
        if !dir.join("primary.rays").exists() {
            eprintln!("NOT RUN: {} is absent (ray sets of the Embree harness)", dir.display());
            continue;
        }
        let tris = load_obj(&shared.join(obj));
        let bvh = Bvh::build(&tris);
        for set in ["primary", "reflection", "diffuse", "shadow"] {
            let rays: Vec<Ray> = read_rays(&dir.join(format!("{set}.rays"))).into_iter().step_by(16).collect();
            let hits = check_binary(&bvh, &rays, &format!("{scene} {set}"));
            assert!(hits > 0, "{scene} {set}: no hits");
        }
    }
}

/// The same tree on every ISA path does the same work: identical counters, ray by ray.
#[test]
fn counters_are_the_same_on_every_isa_path() {
    let mut rng = Pcg32::new(18);
    let tris = soup(&mut rng, 3000, true);
    let bvh = Bvh::build(&tris);
    let mut rays = random_rays(&mut rng, 400, 1.0);
    rays.extend(camera_rays(&mut rng, 256, Vec3::new(0.0, 0.5, -3.0), false));
    let trees = wide_trees(&bvh);
    for width in ["bvh4", "bvh8"] {
        let mut reference: Option<(String, Vec<(TraversalCounters, TraversalCounters)>)> = None;
        for (name, tree) in trees.iter().filter(|(n, _)| n.starts_with(width)) {
            let counts: Vec<_> = rays
                .iter()
                .map(|r| {
                    let (mut a, mut b) = (TraversalCounters::default(), TraversalCounters::default());
                    assert!(same(tree.intersect_counted(r, &mut a), tree.intersect(r)), "{name}");
                    assert_eq!(tree.occluded_counted(r, &mut b), tree.occluded(r), "{name}");
                    (a, b)
                })
                .collect();
            match &reference {
                None => reference = Some((name.clone(), counts)),
                Some((rname, want)) => {
                    for (i, (got, want)) in counts.iter().zip(want).enumerate() {
                        assert_eq!(got, want, "ray {i}: {name} and {rname} count differently");
                    }
                }
            }
        }
        let (_, counts) = reference.expect("at least the scalar path");
        let total = counts.iter().fold(TraversalCounters::default(), |mut acc, (a, b)| {
            acc += *a;
            acc += *b;
            acc
        });
        assert!(total.box_tests > rays.len() as u64 && total.prim_tests > 0, "{width}: {total:?}");
        assert_eq!((total.packet_nodes, total.active_lanes), (0, 0), "single-ray kernels visit no packet nodes");
    }
}

/// A triangle in the plane `x = x0`, spanning `[-1, 1]` in y and z around the x axis.
fn wall(x0: f32) -> [Vec3; 3] {
    [Vec3::new(x0, -1.0, -1.0), Vec3::new(x0, 1.0, -1.0), Vec3::new(x0, 0.0, 1.0)]
}

fn counted(tree: &Tree, r: &Ray) -> (Hit, TraversalCounters, bool, TraversalCounters) {
    let (mut a, mut b) = (TraversalCounters::default(), TraversalCounters::default());
    let h = tree.intersect_counted(r, &mut a);
    let o = tree.occluded_counted(r, &mut b);
    (h, a, o, b)
}

fn work(box_tests: u64, prim_tests: u64) -> TraversalCounters {
    TraversalCounters { box_tests, prim_tests, ..Default::default() }
}

/// Exact work on hand-made trees, the same for both widths and every ISA path. A node visit costs one box test per
/// child, a closest-hit leaf one triangle test per triangle, an any-hit leaf the triangles of each group of blocks
/// tested until one hits.
#[test]
fn exact_counts_on_hand_made_trees() {
    // One triangle: the root has one child, the leaf.
    let one = Bvh::build(&[wall(0.0)]);
    for (name, tree) in wide_trees(&one) {
        let hit = ray(Vec3::new(-2.0, 0.0, 0.0), Vec3::X);
        let (h, a, o, b) = counted(&tree, &hit);
        assert!(h.is_hit() && o, "{name}");
        assert_eq!((a, b), (work(1, 1), work(1, 1)), "{name}: one triangle, hit");
        let miss = ray(Vec3::new(-2.0, 5.0, 0.0), Vec3::X);
        let (h, a, o, b) = counted(&tree, &miss);
        assert!(!h.is_hit() && !o, "{name}");
        assert_eq!((a, b), (work(1, 0), work(1, 0)), "{name}: one triangle, box missed");
    }

    // Four walls along x, far apart: every tree collapses them into one root with four leaf children.
    let walls: Vec<[Vec3; 3]> = (0..4).map(|i| wall(10.0 * i as f32)).collect();
    let four = Bvh::build(&walls);
    for (name, tree) in wide_trees(&four) {
        let w = match &tree {
            Tree::W4(t) => (t.stats().nodes, t.stats().leaves),
            Tree::W8(t) => (t.stats().nodes, t.stats().leaves),
        };
        assert_eq!(w, (1, 4), "{name}: one node, four leaves");
        // From the left: the nearest wall is visited first and hit at t = 5; the three others are culled on pop.
        let (h, a, o, b) = counted(&tree, &ray(Vec3::new(-5.0, 0.1, 0.1), Vec3::X));
        assert_eq!((h.prim, h.t), (0, 5.0), "{name}");
        assert!(o, "{name}");
        assert_eq!((a, b), (work(4, 1), work(4, 1)), "{name}: nearest first, the rest culled");
        // From the right, reversed.
        let (h, a, _, b) = counted(&tree, &ray(Vec3::new(35.0, 0.1, 0.1), -Vec3::X));
        assert_eq!((h.prim, h.t), (3, 5.0), "{name}");
        assert_eq!((a, b), (work(4, 1), work(4, 1)), "{name}: from the right");
        // Starting between walls 1 and 2: wall 0 and 1's boxes lie behind the origin.
        let (h, a, _, b) = counted(&tree, &ray(Vec3::new(12.0, 0.1, 0.1), Vec3::X));
        assert_eq!(h.prim, 2, "{name}");
        assert_eq!((a, b), (work(4, 1), work(4, 1)), "{name}: from between the walls");
        // Above every wall: four box tests, nothing else.
        let (h, a, o, b) = counted(&tree, &ray(Vec3::new(-5.0, 3.0, 0.0), Vec3::X));
        assert!(!h.is_hit() && !o, "{name}");
        assert_eq!((a, b), (work(4, 0), work(4, 0)), "{name}: above the walls");
        // Through the walls' boxes beside the triangles (the boxes' corner, outside each triangle): every leaf
        // is tested and nothing hits.
        let (h, a, o, b) = counted(&tree, &ray(Vec3::new(-5.0, 0.95, 0.9), Vec3::X));
        assert!(!h.is_hit() && !o, "{name}");
        assert_eq!((a, b), (work(4, 4), work(4, 4)), "{name}: every leaf tested, none hit");
    }

    // Five coincident triangles: one leaf of two blocks (the second padded with copies of the fifth triangle).
    let five = Bvh::build(&[wall(0.0); 5]);
    assert_eq!(five.stats().leaves, 1);
    for (name, tree) in wide_trees(&five) {
        let (h, a, o, b) = counted(&tree, &ray(Vec3::new(-1.0, 0.0, 0.0), Vec3::X));
        assert_eq!(h.prim, 0, "{name}: the lowest index of a tie wins");
        assert!(o, "{name}");
        assert_eq!((a, b), (work(1, 5), work(1, 5)), "{name}: five triangles, padding lanes not counted");
    }
}

#[test]
fn images_are_the_same_with_every_kernel_and_isa() {
    use raystream::generate::PacketShape;
    use raystream::policy::Policy;
    use raystream::render::{RenderOptions, Renderer};
    use raystream::trace::Kernel;
    let mut scene = raystream::scene::default_scene();
    scene.image.width = 40;
    scene.image.height = 30;
    let mut renderer = Renderer::new(&scene).unwrap();
    let options = |kernel, p: u32, threads| RenderOptions {
        kernel,
        packet: PacketShape::new(p, p).unwrap(),
        threads,
        ..RenderOptions::default()
    };
    let reference = renderer.render(&Policy::Single, &options(Kernel::Single, 1, 1)).unwrap().image.rgb;
    let mut renders = 0;
    for isa in Isa::available() {
        renderer.set_isa(isa).unwrap();
        assert_eq!(renderer.bvh().isa(), isa);
        for kernel in [Kernel::Single, Kernel::Packet, Kernel::Wide, Kernel::WidePacket, Kernel::Hybrid, Kernel::Auto] {
            for policy in Policy::ALL {
                for (packet, threads) in [(1, 1), (4, 2), (8, 1)] {
                    let image = renderer.render(&policy, &options(kernel, packet, threads)).unwrap().image.rgb;
                    assert!(image == reference, "{isa} {kernel} {policy:?} {packet}x{packet} on {threads} threads");
                    renders += 1;
                }
            }
        }
    }
    assert_eq!(renders, Isa::available().len() * 6 * Policy::ALL.len() * 3);
    // A kernel that cannot run the tests asked is refused, never silently replaced.
    for kernel in [Kernel::WidePacket, Kernel::Hybrid] {
        let moller =
            RenderOptions { triangle_test: raystream::bvh::TriangleTest::MollerTrumbore, ..options(kernel, 4, 1) };
        let err = renderer.render(&Policy::Single, &moller).unwrap_err().to_string();
        assert!(err.contains(&format!("the {kernel} kernel runs only the watertight")), "{err}");
    }
    let moller =
        RenderOptions { triangle_test: raystream::bvh::TriangleTest::MollerTrumbore, ..options(Kernel::Wide, 1, 1) };
    let err = renderer.render(&Policy::Single, &moller).unwrap_err().to_string();
    assert!(err.contains("the wide kernel runs only the watertight"), "{err}");
}
