//! The hard-case suite: inputs that break naive ray tracers, each with why it is hard and what failure it guards
//! against. Every case runs in every kernel (single ray; packets of 2x2, 4x4, 8x8 and 16x16) and, where it renders,
//! with every assembly policy; a failure is reported with the case's name.
//!
//! The suite runs twice: on trees built over each case's geometry, and on a moving mesh: trees built over the
//! geometry warped out of shape, then refit through three deformation steps back onto it ([`Bvh::refit`],
//! [`Renderer::update`]). The answers must be the same bit for bit.

mod common;

use common::*;
use glam::Vec3;
use raystream::bvh::{
    brute_force_intersect, brute_force_occluded, is_degenerate, BoxTest, Bvh, IntersectionTests, RebuildReason,
    TriangleTest, UpdateAction, UpdatePolicy,
};
use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::queue::QueueSet;
use raystream::ray::{Hit, Ray};
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::scene::{shapes, Geometry, Material, Phong, PointLight, Scene};
use raystream::simd::Isa;
use raystream::stream::RayType;
use raystream::trace::{trace_closest, trace_occluded, Kernel};

/// One hard case.
struct Case {
    name: &'static str,
    /// Why the input is hard.
    hard: &'static str,
    /// The failure the case guards against.
    guards: &'static str,
    run: fn() -> Result<(), String>,
}

const CASES: &[Case] = &[
    Case {
        name: "watertight closed mesh",
        hard: "rays aimed exactly at shared vertices and edge midpoints fall on the boundary of two or more triangles",
        guards: "rays slipping between triangles that share an edge (cracks), or kernels disagreeing on them",
        run: watertight_closed_mesh,
    },
    Case {
        name: "axis-parallel and signed-zero directions",
        hard: "zero direction components give infinite reciprocals and 0 * inf = NaN in the slab test; the sign of a \
               zero picks the entry plane",
        guards: "NaN poisoning the box test (culling or admitting at random), rays through box edges and corners \
                 missing, -0.0 treated unlike a tiny negative",
        run: axis_parallel_and_signed_zero,
    },
    Case {
        name: "rays in the plane of a triangle",
        hard: "the edge functions and the determinant are all zero: 0/0 in every formula",
        guards: "NaN distances, hits at arbitrary t, kernels disagreeing",
        run: rays_in_triangle_plane,
    },
    Case {
        name: "equal and near-equal distances: duplicates and near-coplanar layers",
        hard: "exact duplicates tie in t and only the lower id may win; layers a few ulps apart, sub-triangles and \
               reversed copies of one plane differ in t by an ulp or two, and interval ends set at such a t",
        guards: "a leaf test that culls a lane against the best hit so far, or skips the refinement of an any-hit \
                 lane, on a bound that is not conservative (the wrong id at a tie, a loss by an ulp, an occlusion \
                 decided on the unrefined distance)",
        run: ties_and_near_coplanar_layers,
    },
    Case {
        name: "an exact tie across two leaves, the higher id met first",
        hard: "two triangles meet each ray at one distance, bit for bit, from different leaves of the binary tree; \
               the higher id's leaf is entered first (its box reaches towards the ray), so the lower id is found \
               later, at a t equal to the best so far, in a leaf whose box ends at that t",
        guards:
            "a merge of a leaf's hits into the best so far that keeps the hit found first at a tie (it returns the \
                 higher id); checked to fail with the wide walk's tie rule broken so. (A pop cull of entries at \
                 exactly the best t is not caught here: the conservative slab test enters the lower id's leaf a \
                 little before that t.)",
        run: tie_across_leaves_higher_id_first,
    },
    Case {
        name: "small triangles far away",
        hard: "the corners' distance along the ray dwarfs the triangle: an error bound on t that grows with distance \
               over size (pbrt's) exceeds t itself, and culling slack sized by the ray origin swamps the boxes",
        guards: "hits on small, distant triangles lost (a telephoto view of a small object rendering empty), or \
                 returned at a wrong t",
        run: small_distant_triangles,
    },
    Case {
        name: "a small mesh framed from 5 to 5000 units",
        hard: "the same rays, in exact arithmetic, start ever further away: every rounding grows with the distance",
        guards: "hits thinning out with distance; a closed mesh leaking at a distance",
        run: small_mesh_from_afar,
    },
    Case {
        name: "scale 1e-4, 1, 1e6 and far from the origin",
        hard: "fixed epsilons in scene units are too large for tiny scenes and too small for huge or far-off ones",
        guards: "shadow acne, light leaks at contacts, glass losing its back face, images changing with units",
        run: scale_invariance,
    },
    Case {
        name: "shadow acne on a floor lit at grazing angles",
        hard: "a shadow ray leaving a surface at a few degrees re-meets it within the hit point's rounding error",
        guards: "self-shadowed speckles (acne) when the spawn offset is too small for the scale or the distance from \
                 the origin",
        run: no_acne_at_grazing_light,
    },
    Case {
        name: "grazing incidence on a glass slab",
        hard: "Fresnel reflectance tends to 1 and the refracted ray runs nearly along the surface; cos_i near 0",
        guards: "R + T != 1 (energy created or lost), NaN from sqrt of a negative, self-hits of the grazing child",
        run: grazing_glass_slab,
    },
    Case {
        name: "total internal reflection in a sphere and a prism",
        hard: "sin^2 t >= 1 inside dense glass; rays bounce inside many times",
        guards: "energy increasing, NaN refraction directions, rays escaping through the surface they reflect off",
        run: total_internal_reflection,
    },
    Case {
        name: "nested dielectrics: glass in glass, liquid in glass",
        hard: "the index on each side of an interface depends on the media the ray is already in",
        guards: "wrong relative index (energy created), medium stack corruption, NaN",
        run: nested_dielectrics,
    },
    Case {
        name: "smooth mirror and glass spheres",
        hard: "interpolated shading normals disagree with the flat facets the rays travel against, most near \
               silhouettes: reflected by the shading normal, a ray can point into the surface, refracted, back out",
        guards: "rays leaking into a closed mirror or back out of glass, energy created by a smoothed interface, \
                 smoothing that does not reach the image",
        run: smooth_spheres,
    },
    Case {
        name: "origins near the edges of a rotated box",
        hard: "a per-coordinate ULP offset is not along the normal: near an edge its drift crosses the plane of the \
               neighbouring face",
        guards: "a refracted ray starting outside the box it just entered, so its medium stack records an exit \
                 (speckles in nested glass)",
        run: offsets_near_rotated_edges,
    },
    Case {
        name: "degenerate and sliver triangles",
        hard: "zero-area triangles have no normal; slivers have edge functions at the precision limit",
        guards: "NaN normals reaching the film, degenerate triangles hit, uncounted drops, NaN input accepted",
        run: degenerate_and_slivers,
    },
    Case {
        name: "ray depth 50 through stacked glass",
        hard: "each interface splits a ray; the tree reaches the depth limit",
        guards: "queue overflow, rays in flight beyond the design bound, stack overflow",
        run: deep_stacked_glass,
    },
];

#[test]
fn hard_cases() {
    run_cases();
}

#[test]
fn hard_cases_on_a_moving_mesh() {
    MOVING.set(true);
    run_cases();
}

thread_local! {
    /// This thread runs the suite on refit trees ([`tree_for`], [`renderer_for`]).
    static MOVING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Deformation steps the moving mesh goes through before it reaches the case's geometry.
const STEPS: u32 = 3;

/// `p` warped by deformation step `k` of the moving mesh (0: not at all): a smooth, non-rigid warp by a fraction of
/// the geometry's size `size` around `center`, so shared vertices move together and boxes change shape.
fn warp(p: Vec3, k: u32, center: Vec3, size: f32) -> Vec3 {
    if k == 0 || !p.is_finite() {
        return p;
    }
    let (q, s) = ((p - center) / size, k as f32);
    p + size * 0.15 * s * Vec3::new((3.0 * q.y + s).sin(), (2.0 * q.z - s).sin(), (4.0 * q.x + 0.5 * s).sin())
}

/// The centre and size of the finite points of `points`.
fn extent(points: impl Iterator<Item = Vec3>) -> (Vec3, f32) {
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for p in points.filter(|p| p.is_finite()) {
        (lo, hi) = (lo.min(p), hi.max(p));
    }
    if lo.x > hi.x {
        return (Vec3::ZERO, 1.0);
    }
    ((lo + hi) * 0.5, (hi - lo).max_element().max(f32::MIN_POSITIVE))
}

/// The tree the kernels trace `tris` through: built over them, or on the moving mesh, built over them warped and
/// refit step by step onto them.
fn tree_for(tris: &[[Vec3; 3]]) -> Result<Bvh, String> {
    if !MOVING.get() {
        return Ok(Bvh::build(tris));
    }
    let (c, size) = extent(tris.iter().flatten().copied());
    // A triangle the warp would collapse (a tiny one far out, rounded) stays where it is: a tree built without
    // it could not be refit onto it.
    let at = |k: u32| -> Vec<[Vec3; 3]> {
        let keep = |t: &[Vec3; 3], w: [Vec3; 3]| if is_degenerate(&w) && !is_degenerate(t) { *t } else { w };
        tris.iter().map(|t| keep(t, t.map(|p| warp(p, k, c, size)))).collect()
    };
    let mut bvh = Bvh::build(&at(STEPS));
    bvh.wide();
    for k in (0..STEPS).rev() {
        bvh.refit(&at(k)).map_err(|e| format!("refit to step {k}: {e}"))?;
    }
    Ok(bvh)
}

/// The renderer of `scene`: made from it, or on the moving mesh, made from it warped and updated step by step onto
/// it (refit whatever the SAH says; rebuilt only where the warp collapsed a triangle that then opens up again).
fn renderer_for(scene: &Scene) -> Result<Renderer, String> {
    if !MOVING.get() {
        return Renderer::new(scene).map_err(|e| e.to_string());
    }
    let (c, size) = extent(scene.geometry.positions.iter().copied());
    let mut s = scene.clone();
    let at = |k: u32| -> Vec<Vec3> { scene.geometry.positions.iter().map(|&p| warp(p, k, c, size)).collect() };
    s.geometry.positions = at(STEPS);
    let mut renderer = Renderer::new(&s).map_err(|e| e.to_string())?;
    renderer.set_update_policy(UpdatePolicy::REFIT);
    for k in (0..STEPS).rev() {
        s.geometry.positions = at(k);
        let report = renderer.update(&s).map_err(|e| format!("update to step {k}: {e}"))?;
        if report.action == UpdateAction::Rebuild(RebuildReason::Degraded) {
            return Err(format!("update to step {k} rebuilt: {report:?}"));
        }
    }
    Ok(renderer)
}

fn run_cases() {
    let mut failures = Vec::new();
    for case in CASES {
        if let Err(e) = (case.run)() {
            failures
                .push(format!("{}: {e}\n    (hard because {}; guards against {})", case.name, case.hard, case.guards));
        }
    }
    assert!(failures.is_empty(), "{} hard case(s) failed:\n{}", failures.len(), failures.join("\n"));
}

/// Packet sizes of the packet kernel: 2x2, 4x4, 8x8, 16x16.
const PACKETS: [usize; 4] = [4, 16, 64, 256];

/// Traces `rays` in every kernel (the wide one on every SIMD path this machine has) and checks that all agree bit for bit with brute force, closest hit and occlusion.
/// Returns the hits.
fn all_kernels(tris: &[[Vec3; 3]], rays: &[Ray]) -> Result<Vec<Hit>, String> {
    let bvh = tree_for(tris)?;
    let reference: Vec<Hit> = rays.iter().map(|r| brute_force_intersect(tris, r, TriangleTest::Watertight)).collect();
    let ref_occ: Vec<bool> = rays.iter().map(|r| brute_force_occluded(tris, r, TriangleTest::Watertight)).collect();
    let mut kernels = vec![(Kernel::Single, 1, Isa::Scalar)];
    kernels.extend(PACKETS.iter().map(|&p| (Kernel::Packet, p, Isa::Scalar)));
    // The wide kernel on every SIMD path this machine has.
    kernels.extend(Isa::available().into_iter().map(|isa| (Kernel::Wide, 1, isa)));
    for (kernel, packet, isa) in kernels {
        let mut bvh = bvh.clone();
        bvh.set_isa(isa).map_err(|e| e.to_string())?;
        let kernel_name = if kernel == Kernel::Wide { format!("Wide/{isa}") } else { format!("{kernel:?}") };
        let hits = trace_closest(&bvh, rays, kernel, packet, 1).map_err(|e| e.to_string())?;
        let occ = trace_occluded(&bvh, rays, kernel, packet, 1).map_err(|e| e.to_string())?;
        let kernel = kernel_name;
        for (i, ray) in rays.iter().enumerate() {
            let (h, r) = (hits[i], reference[i]);
            if h.t.is_nan() {
                return Err(format!("{kernel} x{packet}: NaN t for {ray:?}"));
            }
            if h.t.to_bits() != r.t.to_bits() || h.prim != r.prim {
                return Err(format!("{kernel} x{packet}: {h:?}, brute force {r:?}, for {ray:?}"));
            }
            if occ[i] != ref_occ[i] || occ[i] != r.is_hit() {
                return Err(format!("{kernel} x{packet}: occluded {} but hit {:?} for {ray:?}", occ[i], r));
            }
        }
    }
    Ok(reference)
}

fn ray(origin: Vec3, direction: Vec3) -> Ray {
    Ray { origin, direction, tnear: 0.0, tfar: f32::INFINITY }
}

fn triangles(g: &Geometry) -> Vec<[Vec3; 3]> {
    g.triangles()
}

fn watertight_closed_mesh() -> Result<(), String> {
    for (label, g, inside) in [
        ("icosphere", shapes::icosphere(Vec3::new(0.3, -0.2, 0.1), 1.7, 3), Vec3::new(0.3, -0.2, 0.1)),
        ("icosphere, off-centre eye", shapes::icosphere(Vec3::ZERO, 1.0, 2), Vec3::new(0.21, -0.13, 0.37)),
        ("cuboid", shapes::cuboid(Vec3::new(1.0, 2.0, 3.0), Vec3::new(2.0, 0.5, 7.0)), Vec3::new(1.1, 2.05, 2.7)),
    ] {
        let tris = triangles(&g);
        let mut targets: Vec<Vec3> = g.positions.clone();
        for t in &g.indices {
            for k in 0..3 {
                targets.push((g.positions[t[k] as usize] + g.positions[t[(k + 1) % 3] as usize]) * 0.5);
            }
        }
        let rays: Vec<Ray> = targets.iter().map(|&p| ray(inside, p - inside)).collect();
        let hits = all_kernels(&tris, &rays)?;
        let missed = hits.iter().filter(|h| !h.is_hit()).count();
        if missed > 0 {
            return Err(format!("{label}: {missed} of {} rays from inside escaped", rays.len()));
        }
    }
    Ok(())
}

/// The 26 points of the box `[-1, 1]^3` at face centres, edge midpoints and corners.
fn box_targets() -> Vec<Vec3> {
    let mut v = Vec::new();
    for x in [-1.0f32, 0.0, 1.0] {
        for y in [-1.0f32, 0.0, 1.0] {
            for z in [-1.0f32, 0.0, 1.0] {
                if (x, y, z) != (0.0, 0.0, 0.0) {
                    v.push(Vec3::new(x, y, z));
                }
            }
        }
    }
    v
}

/// `v` with each zero component given the sign of octant `o`'s bit for that axis.
fn signed_zeros(v: Vec3, o: u32) -> Vec3 {
    let z = |c: f32, bit: u32| {
        if c == 0.0 {
            if o >> bit & 1 == 1 {
                -0.0
            } else {
                0.0
            }
        } else {
            c
        }
    };
    Vec3::new(z(v.x, 0), z(v.y, 1), z(v.z, 2))
}

fn axis_parallel_and_signed_zero() -> Result<(), String> {
    let g = shapes::cuboid(Vec3::ZERO, Vec3::splat(2.0));
    let tris = triangles(&g);
    let mut must_hit = Vec::new();
    let mut any = Vec::new();
    for target in box_targets() {
        for o in 0..8 {
            // From outside, straight at the target: faces, edges and corners.
            must_hit.push(ray(signed_zeros(target * 3.0, o), signed_zeros(-2.0 * target, o)));
            // From the centre (a signed-zero origin), out through the target.
            must_hit.push(ray(signed_zeros(Vec3::ZERO, o), signed_zeros(target, o)));
            // Along a face plane or an edge line from outside: touching the box only on its boundary.
            let along = Vec3::new(target.x, target.y, 3.0);
            any.push(ray(signed_zeros(along, o), signed_zeros(Vec3::new(0.0, 0.0, -1.0), o)));
            // Parallel to a face, just inside and just outside it.
            for eps in [-1e-6f32, 1e-6] {
                any.push(ray(signed_zeros(Vec3::new(1.0 + eps, target.y * 0.5, -3.0), o), Vec3::new(0.0, 0.0, 1.0)));
            }
        }
    }
    let hits = all_kernels(&tris, &must_hit)?;
    if let Some((r, h)) = must_hit.iter().zip(&hits).find(|(_, h)| !h.is_hit()) {
        return Err(format!("{r:?} missed the box ({h:?})"));
    }
    all_kernels(&tris, &any)?;
    Ok(())
}

fn rays_in_triangle_plane() -> Result<(), String> {
    let tris = vec![[Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)]];
    let mut rays = Vec::new();
    for o in 0..8 {
        for (org, dir) in [
            (Vec3::new(-3.0, 0.0, 0.0), Vec3::X),
            (Vec3::new(0.0, -3.0, 0.0), Vec3::Y),
            (Vec3::new(-3.0, -3.0, 0.0), Vec3::new(1.0, 1.0, 0.0)),
            (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.3, 0.0)),
            (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, 0.0, 0.0)), // along an edge
        ] {
            rays.push(ray(signed_zeros(org, o), signed_zeros(dir, o)));
        }
    }
    let hits = all_kernels(&tris, &rays)?;
    if let Some(h) = hits.iter().find(|h| h.is_hit() && !h.t.is_finite()) {
        return Err(format!("in-plane hit with t {}", h.t));
    }
    Ok(())
}

/// Duplicates, near-coplanar layers, sub-triangles and reversed copies of one tilted triangle, and overlapping
/// tiles of one axis-aligned plane (exact ties across leaves), in a scrambled id order, from both sides; each ray also with its interval ending (or starting) at the reference hit's `t` and one
/// ulp either side of it, so the occlusion answer turns on the last bit of the refined distance.
fn ties_and_near_coplanar_layers() -> Result<(), String> {
    let base = [Vec3::new(-1.0, -1.0, 0.1), Vec3::new(1.0, -0.9, -0.2), Vec3::new(-0.1, 1.0, 0.05)];
    let ulps = |p: Vec3, k: u32| Vec3::new(p.x, p.y, f32::from_bits(p.z.to_bits() + k));
    let mid = |a: Vec3, b: Vec3| (a + b) * 0.5;
    let [a, b, c] = base;
    let mut layers = Vec::new();
    for k in 0..4 {
        for _copy in 0..3 {
            layers.push(base.map(|p| ulps(p, k)));
        }
        layers.push([ulps(b, k), ulps(a, k), ulps(c, k)]);
        layers.push([ulps(c, k), ulps(a, k), ulps(b, k)]);
    }
    // The four midpoint sub-triangles: the same plane as far as f32 midpoints allow, other corners, other boxes.
    let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
    for t in [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]] {
        layers.push(t);
        layers.push(t);
    }
    // Overlapping tiles of three sizes in the plane z = 0.5: along an axis every refined distance is exactly
    // `(0.5 - o.z) / d.z`, so a ray meets two to six of them at one `t` bit for bit, in different leaves.
    for size in [2.0f32, 1.0, 0.5] {
        let cells = (2.0 / size) as i32;
        for i in 0..cells {
            for j in 0..cells {
                let (x, y) = (-1.0 + size * i as f32, -1.0 + size * j as f32);
                let p = |dx: f32, dy: f32| Vec3::new(x + dx * size, y + dy * size, 0.5);
                layers.push([p(-0.1, -0.1), p(1.1, -0.1), p(-0.1, 1.1)]);
                layers.push([p(1.1, 1.1), p(-0.1, 1.1), p(1.1, -0.1)]);
            }
        }
    }
    // A fan of long blades in the same plane, each overlapping the others only around the centre, where rays
    // meet all of them at one `t`: their boxes and centroids lie apart, so the tree puts them in different leaves
    // and a tie is decided across leaf tests, in the traversal's order, not within one.
    for k in 0..12 {
        let a = k as f32 * std::f32::consts::TAU / 12.0;
        let (u, v) = (Vec3::new(a.cos(), a.sin(), 0.0), Vec3::new(-a.sin(), a.cos(), 0.0));
        let c = Vec3::new(0.0, 0.0, 0.5);
        layers.push([c - 0.2 * u + 0.1 * v, c - 0.2 * u - 0.1 * v, c + 3.0 * u]);
    }
    // A scrambled id order (a stride prime to the count), so ids do not follow the layers or the tree's leaves.
    let n = layers.len();
    let Some(stride) = [3, 5, 7, 11].into_iter().find(|k| n % k != 0) else {
        return Err(format!("{n} triangles: no stride for the scramble"));
    };
    let tris: Vec<[Vec3; 3]> = (0..n).map(|i| layers[(i * stride) % n]).collect();
    let mut rays = Vec::new();
    for side in [3.0f32, -3.0] {
        for i in 0..9 {
            for j in 0..9 {
                let target = Vec3::new(-0.8 + 0.2 * i as f32, -0.8 + 0.2 * j as f32, 0.0);
                // And one ray through the fan's centre, 0.01 apart.
                let centre = Vec3::new(-0.04 + 0.01 * i as f32, -0.04 + 0.01 * j as f32, 0.5);
                rays.push(ray(centre + Vec3::new(0.2, 0.1, side), -Vec3::new(0.2, 0.1, side)));
                let origin = Vec3::new(0.3 * side, -0.2 * side, side);
                let r = ray(origin, target - origin);
                let h = brute_force_intersect(&tris, &r, TriangleTest::Watertight);
                rays.push(r);
                if h.is_hit() {
                    let t = h.t;
                    let (down, up) = (f32::from_bits(t.to_bits() - 1), f32::from_bits(t.to_bits() + 1));
                    for tfar in [down, t, up] {
                        rays.push(Ray { tfar, ..r });
                    }
                    for tnear in [t, up] {
                        rays.push(Ray { tnear, ..r });
                    }
                }
            }
        }
    }
    let hits = all_kernels(&tris, &rays)?;
    // The test has teeth only if ties happen: most rays through the middle hit several triangles at one t.
    let tied = rays
        .iter()
        .zip(&hits)
        .filter(|(r, h)| h.is_hit() && tris.iter().enumerate().filter(|(_, t)| hit_t(t, r) == Some(h.t)).count() >= 2)
        .count();
    if tied < 50 {
        return Err(format!("only {tied} rays hit two or more triangles at exactly their closest t"));
    }
    Ok(())
}

/// Rays along -z meet, at z = 0.5, a flat triangle `low` (the lower id) and a tilted one `high` whose plane
/// crosses z = 0.5 on the rays' line (x = 0): the distance refined in double precision is exactly 2.5 for both (small
/// dyadic corners, so every product is exact). Each sits in a cluster of its own far out along x (so the tree
/// gives them different leaves, and the binary tree's leaves are checked for it); `high` rises to z = 1 towards the
/// rays, so its leaf is entered at t = 2, while `low`'s cluster lies at or below z = 0.5, so its leaf is entered at
/// the tie's t (the conservative slab test's entry falls a little before it). Every kernel must return `low`.
fn tie_across_leaves_higher_id_first() -> Result<(), String> {
    let (z0, span) = (0.5f32, 40.0f32);
    // `low`: flat at z0, from the cluster at +span back over the rays (x = 0, y in [-0.5, 0.5]).
    let low = [Vec3::new(-1.0, -1.0, z0), Vec3::new(span, -1.0, z0), Vec3::new(-1.0, span, z0)];
    // `high`: the plane z = z0 + x / 4, which crosses z0 on the rays' line x = 0, from x = 2 (z = 1) out to the
    // cluster at -span.
    let plane = |x: f32, y: f32| Vec3::new(x, y, z0 + x / 4.0);
    let high = [plane(2.0, -1.0), plane(2.0, 1.5), plane(-span, 0.0)];
    let mut tris = vec![low];
    // Each cluster: seven small triangles the rays never meet, `low`'s flat at or below z0.
    for k in 0..7 {
        let (x, y) = (span - 1.0 - k as f32 * 0.5, 6.0 + k as f32 * 0.25);
        tris.push([Vec3::new(x, y, z0), Vec3::new(x + 0.4, y, z0 - 0.25), Vec3::new(x, y + 0.4, z0)]);
    }
    for k in 0..7 {
        let (x, y) = (-span + 1.0 + k as f32 * 0.5, 6.0 + k as f32 * 0.25);
        tris.push([plane(x, y), plane(x + 0.4, y), plane(x, y + 0.4)]);
    }
    tris.push(high);
    let (low_id, high_id) = (0u32, tris.len() as u32 - 1);
    let bvh = Bvh::build(&tris);
    let leaf_of = |id: u32| {
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let n = bvh.node(i);
            if !n.is_leaf() {
                stack.extend([n.index, n.index + 1]);
            } else if bvh.leaf_triangles(n).any(|t| t == id) {
                return Some(i);
            }
        }
        None
    };
    if leaf_of(low_id) == leaf_of(high_id) {
        return Err("the two tied triangles share a leaf of the binary tree: the case tests nothing".into());
    }
    let mut rays = Vec::new();
    for j in 0..9 {
        rays.push(ray(Vec3::new(0.0, -0.5 + 0.125 * j as f32, 3.0), Vec3::new(0.0, 0.0, -1.0)));
    }
    let hits = all_kernels(&tris, &rays)?;
    for (r, h) in rays.iter().zip(&hits) {
        let (tl, th) = (hit_t(&tris[low_id as usize], r), hit_t(&tris[high_id as usize], r));
        if tl != Some(2.5) || th != Some(2.5) || h.prim != low_id {
            return Err(format!("no exact tie won by the lower id for {r:?}: {tl:?} and {th:?}, hit {h:?}"));
        }
    }
    Ok(())
}

/// The reference distance of `r` to the single triangle `t`.
fn hit_t(t: &[Vec3; 3], r: &Ray) -> Option<f32> {
    let h = brute_force_intersect(std::slice::from_ref(t), r, TriangleTest::Watertight);
    h.is_hit().then_some(h.t)
}

/// Distances and triangle sizes of the far-triangle table.
const FAR_DISTANCES: [f32; 6] = [10.0, 1e2, 1e3, 1e4, 1e5, 1e6];
const FAR_SIZES: [f32; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];
/// Relative error allowed on a far hit's t: a few ULPs (the kernels refine t in double precision).
const FAR_T_REL: f64 = 1e-6;
/// Beyond this distance-to-size ratio an oblique ray is not tested: its ray-space coordinates are rounded to ULPs
/// of the distance (2^-24 * 1e6 of the size at the limit, a few percent of the margin left inside the triangle),
/// so no single-precision test, Embree's included, can resolve the triangle any more. Axis-parallel rays have no
/// such limit (the shear is zero) and are tested at every ratio.
const FAR_OBLIQUE_MAX_RATIO: f32 = 1e6;

/// The far-triangle table: a triangle of size `s` in the plane z = 0, distance `d` away along axis-parallel and
/// oblique rays, from both sides; two neighbours beside it so the tree has boxes to cull. Every ray must hit the
/// triangle (index 0) at the exact t of its line, within [`FAR_T_REL`], in every kernel.
fn small_distant_triangles() -> Result<(), String> {
    let mut tested = 0;
    for &d in &FAR_DISTANCES {
        for &s in &FAR_SIZES {
            // The origin of the plane lies a quarter of the size inside two edges, 0.35 of it inside the third.
            let tri = |dx: f32, dy: f32| {
                [
                    Vec3::new(dx - 0.25 * s, dy - 0.25 * s, 0.0),
                    Vec3::new(dx + 0.75 * s, dy - 0.25 * s, 0.0),
                    Vec3::new(dx - 0.25 * s, dy + 0.75 * s, 0.0),
                ]
            };
            let tris = vec![tri(0.0, 0.0), tri(1.5 * s, 0.0), tri(0.0, -1.5 * s)];
            // (ray, exact t of its line on the plane z = 0, computed in double precision from the f32 ray).
            let mut rays = Vec::new();
            let mut add = |origin: Vec3, direction: Vec3| {
                let t = -f64::from(origin.z) / f64::from(direction.z);
                rays.push((ray(origin, direction), t));
            };
            for side in [1.0f32, -1.0] {
                // Axis-parallel, at the inner point and off it.
                add(Vec3::new(0.0, 0.0, side * d), Vec3::new(0.0, 0.0, -side));
                add(Vec3::new(0.1 * s, 0.2 * s, side * d), Vec3::new(0.0, 0.0, -side));
                if d / s <= FAR_OBLIQUE_MAX_RATIO {
                    // Oblique with binary-fraction directions: origins are exact, lines pass exactly through the
                    // inner point and t = d. One has z dominant, the other x (another axis permutation in the
                    // watertight test).
                    for dir in [Vec3::new(-0.5, -0.25, -1.0), Vec3::new(-1.0, -0.5, -0.75)] {
                        let dir = Vec3::new(dir.x, dir.y, dir.z * side);
                        add(-d * dir, dir);
                    }
                    // Oblique with a direction that is not a binary fraction, aimed at a point inside.
                    let dir = Vec3::new(-0.3, 0.7, -side).normalize();
                    add(Vec3::new(0.05 * s, 0.05 * s, 0.0) - d * dir, dir);
                }
            }
            for (r, t) in &rays {
                // The test's own premise: the line of the f32 ray crosses the plane well inside triangle 0.
                let p = r.origin.as_dvec3() + *t * r.direction.as_dvec3();
                let (x, y) = (p.x / f64::from(s), p.y / f64::from(s));
                if !(x > -0.2 && y > -0.2 && x + y < 0.45) {
                    return Err(format!("test set-up: {r:?} crosses the plane at {p}, not well inside"));
                }
            }
            let only: Vec<Ray> = rays.iter().map(|(r, _)| *r).collect();
            let hits = all_kernels(&tris, &only)?;
            for ((r, t), h) in rays.iter().zip(&hits) {
                let err = (f64::from(h.t) - t).abs() / t;
                if h.prim != 0 || err > FAR_T_REL {
                    return Err(format!(
                        "size {s} at distance {d}: {h:?} for {r:?}, expected triangle 0 at t = {t} (relative error \
                         {err:.1e}, allowed {FAR_T_REL:.0e})"
                    ));
                }
            }
            tested += rays.len();
        }
    }
    // 6 distances x 5 sizes x 2 sides x 2 axis-parallel rays, plus 3 oblique rays per side where resolvable.
    let oblique = FAR_DISTANCES.iter().flat_map(|&d| FAR_SIZES.map(|s| d / s)).filter(|&q| q <= FAR_OBLIQUE_MAX_RATIO);
    let expected = 6 * 5 * 2 * 2 + oblique.count() * 2 * 3;
    if tested != expected {
        return Err(format!("tested {tested} rays, expected {expected}"));
    }
    Ok(())
}

/// A closed icosphere of radius 0.1 (1,280 triangles about 0.01 across) under a grid of parallel rays that start
/// 5, 50, 500 and 5,000 units away: in exact arithmetic the same lines at every distance. The expectation comes from
/// double precision: a line hits iff it crosses the convex hull of the projected vertices. Rays further inside it
/// than the single-precision rounding at that distance (`4 * 2^-24 * distance`) must hit, rays as far outside
/// must miss; near the silhouette either is right. Hits well inside must have the double-precision t.
fn small_mesh_from_afar() -> Result<(), String> {
    const R: f32 = 0.1;
    let g = shapes::icosphere(Vec3::ZERO, R, 3);
    let tris = triangles(&g);
    // Grid points on z = 0, 2^-8 apart: exact, and exact after adding the origins' offsets up to 5,000.
    let h = 1.0 / 256.0;
    let grid: Vec<Vec3> =
        (-28..=28).flat_map(|i| (-28..=28).map(move |j| Vec3::new(i as f32 * h, j as f32 * h, 0.0))).collect();
    for dir in [Vec3::new(0.0, 0.0, -1.0), Vec3::new(-0.5, -0.25, -1.0)] {
        let d64 = dir.as_dvec3();
        let hull = convex_hull(g.positions.iter().map(|v| {
            let v = v.as_dvec3();
            let p = v - (v.z / d64.z) * d64;
            (p.x, p.y)
        }));
        for distance in [5.0f32, 50.0, 500.0, 5000.0] {
            let rays: Vec<Ray> = grid.iter().map(|&q| ray(q - distance * dir, dir)).collect();
            let hits = all_kernels(&tris, &rays)?;
            let eps = 4.0 * f64::from(distance) / 16_777_216.0;
            let (mut must_hit, mut unsure) = (0, 0);
            for ((r, q), h) in rays.iter().zip(&grid).zip(&hits) {
                let inside = hull_margin(&hull, (f64::from(q.x), f64::from(q.y)));
                if inside.abs() <= eps {
                    unsure += 1;
                    continue;
                }
                if (inside > 0.0) != h.is_hit() {
                    return Err(format!(
                        "direction {dir} from {distance}: {r:?} is {inside:.2e} inside the silhouette but got {h:?}"
                    ));
                }
                must_hit += (inside > 0.0) as usize;
                if inside > 0.3 * f64::from(R) {
                    let want = closest_f64(&tris, r);
                    let err = (f64::from(h.t) - want).abs() / want;
                    if err > FAR_T_REL {
                        return Err(format!(
                            "direction {dir} from {distance}: {r:?} hit at t = {} , double precision says {want} \
                             (relative error {err:.1e})",
                            h.t
                        ));
                    }
                }
            }
            // The band near the silhouette stays thin, so the checks above cover nearly every ray.
            if unsure * 20 > rays.len() || must_hit < rays.len() / 3 {
                return Err(format!("from {distance}: {unsure} rays near the silhouette, {must_hit} inside"));
            }
        }
    }
    Ok(())
}

/// Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain).
fn convex_hull(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let mut p: Vec<(f64, f64)> = points.collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0);
    let mut hull: Vec<(f64, f64)> = Vec::new();
    // The lower chain left to right, then the upper one right to left.
    for chain in [p.clone(), p.iter().rev().copied().collect()] {
        let start = hull.len();
        for q in chain {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// How far `q` lies inside the convex polygon `hull` (counter-clockwise): the least distance to an edge's line when
/// inside, minus the largest such distance when outside (at most the true distance, so "clearly outside" holds).
fn hull_margin(hull: &[(f64, f64)], q: (f64, f64)) -> f64 {
    let mut margin = f64::INFINITY;
    for (k, &a) in hull.iter().enumerate() {
        let b = hull[(k + 1) % hull.len()];
        let (ex, ey) = (b.0 - a.0, b.1 - a.1);
        let dist = (ex * (q.1 - a.1) - ey * (q.0 - a.0)) / ex.hypot(ey);
        margin = margin.min(dist);
    }
    margin
}

/// The closest hit distance of `r` over `tris` in double precision (Möller–Trumbore with a tiny tolerance, so a
/// line through a shared edge hits one side); `inf` if none.
fn closest_f64(tris: &[[Vec3; 3]], r: &Ray) -> f64 {
    let (o, d) = (r.origin.as_dvec3(), r.direction.as_dvec3());
    let mut best = f64::INFINITY;
    for t in tris {
        let (a, b, c) = (t[0].as_dvec3(), t[1].as_dvec3(), t[2].as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det == 0.0 {
            continue;
        }
        let s = o - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let tol = 1e-9;
        if u >= -tol && v >= -tol && u + v <= 1.0 + tol {
            let t = e2.dot(q) / det;
            if t > 0.0 {
                best = best.min(t);
            }
        }
    }
    best
}

// ---- rendering cases ---------------------------------------------------------------------------------------------

/// Every policy with every camera packet (1x1 runs the single-ray kernel throughout, the others the packet
/// kernel); checks the images agree bit for bit, that nothing non-finite reached the film, and returns one render.
fn render_everywhere(scene: &Scene) -> Result<RenderOutput, String> {
    let renderer = renderer_for(scene)?;
    let opts = |p: u32| RenderOptions { packet: PacketShape::new(p, p).unwrap(), threads: 1, ..Default::default() };
    let reference = renderer.render(&Policy::Single, &opts(1)).map_err(|e| e.to_string())?;
    for policy in Policy::ALL {
        for p in [1, 2, 4, 8, 16] {
            let out = renderer.render(&policy, &opts(p)).map_err(|e| e.to_string())?;
            if out.image.rgb.iter().zip(&reference.image.rgb).any(|(a, b)| a.to_bits() != b.to_bits()) {
                return Err(format!("image differs with policy {policy:?}, packet {p}x{p}"));
            }
        }
    }
    if reference.stats.rejected_contributions != 0 {
        return Err(format!("{} non-finite film contributions", reference.stats.rejected_contributions));
    }
    if let Some(c) = reference.image.rgb.iter().find(|c| !c.is_finite() || **c < 0.0) {
        return Err(format!("pixel value {c}"));
    }
    Ok(reference)
}

fn add_geometry(s: &mut Scene, g: &Geometry, material: u32) {
    let base = s.geometry.positions.len() as u32;
    s.geometry.positions.extend(&g.positions);
    s.geometry.indices.extend(g.indices.iter().map(|t| t.map(|v| v + base)));
    s.geometry.material_of.extend(std::iter::repeat_n(material, g.len()));
}

/// A contact scene: a diffuse floor, a diffuse box standing on it, a glass slab and a mirror, one light; everything
/// multiplied by `scale` and moved by `offset`, light intensity scaled by `scale^2` so radiance is unchanged.
fn contact_scene(scale: f32, offset: Vec3) -> Scene {
    let at = |p: Vec3| p * scale + offset;
    let mut s = empty_scene(at(Vec3::new(0.0, 2.0, 5.0)), at(Vec3::new(0.0, 0.5, 0.0)), 32, 24);
    let floor = add_material(&mut s, "floor", diffuse(0.8));
    let wall = add_material(&mut s, "box", diffuse(0.5));
    let glass_m = add_material(&mut s, "glass", glass(1.5));
    let mirror_m = add_material(&mut s, "mirror", mirror(0.9));
    add_quad(
        &mut s,
        [
            at(Vec3::new(-4.0, 0.0, -4.0)),
            at(Vec3::new(-4.0, 0.0, 4.0)),
            at(Vec3::new(4.0, 0.0, 4.0)),
            at(Vec3::new(4.0, 0.0, -4.0)),
        ],
        floor,
    );
    add_box(&mut s, at(Vec3::new(-1.5, 0.0, -1.0)), at(Vec3::new(-0.5, 1.0, 0.0)), wall);
    add_box(&mut s, at(Vec3::new(0.2, 0.0, -0.5)), at(Vec3::new(1.2, 1.2, -0.3)), glass_m);
    add_quad(
        &mut s,
        [
            at(Vec3::new(-3.0, 0.0, -2.0)),
            at(Vec3::new(3.0, 0.0, -2.0)),
            at(Vec3::new(3.0, 3.0, -2.0)),
            at(Vec3::new(-3.0, 3.0, -2.0)),
        ],
        mirror_m,
    );
    s.lights.push(
        PointLight { position: at(Vec3::new(1.0, 3.0, 2.0)), intensity: Vec3::splat(20.0 * scale * scale) }.into(),
    );
    s.background = Vec3::new(0.1, 0.1, 0.2);
    s
}

/// Fraction of pixels differing by more than `tol` (relative to the reference's mean), and the mean difference.
fn image_difference(a: &RenderOutput, b: &RenderOutput, tol: f32) -> (f32, f32) {
    let mean = a.image.rgb.iter().sum::<f32>() / a.image.rgb.len() as f32;
    let (mut bad, mut sum) = (0usize, 0.0f32);
    for (pa, pb) in a.image.rgb.chunks(3).zip(b.image.rgb.chunks(3)) {
        let d = pa.iter().zip(pb).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        sum += d;
        bad += (d > tol * mean) as usize;
    }
    let n = a.image.rgb.len() / 3;
    (bad as f32 / n as f32, sum / n as f32 / mean)
}

fn scale_invariance() -> Result<(), String> {
    let unit = render_everywhere(&contact_scene(1.0, Vec3::ZERO))?;
    // The unit scene itself must be free of acne: the lit floor in front of the box is smooth, so the fraction of
    // floor pixels much darker than their neighbours is a direct acne detector; compare against scales instead.
    for (label, scale, offset, max_bad) in [
        ("1e-4", 1e-4f32, Vec3::ZERO, 0.01f32),
        ("1e6", 1e6, Vec3::ZERO, 0.01),
        ("1 at (1e3, 1e3, 1e3)", 1.0, Vec3::splat(1e3), 0.03),
        ("1e6 at (1e9, -1e9, 1e9)", 1e6, Vec3::new(1e9, -1e9, 1e9), 0.03),
    ] {
        let out = render_everywhere(&contact_scene(scale, offset))?;
        let (bad, mean) = image_difference(&unit, &out, 0.05);
        if bad > max_bad || mean > 0.01 {
            return Err(format!(
                "scale {label}: {:.1}% of pixels differ by > 5% from scale 1 (allowed {:.0}%), mean relative \
                 difference {mean:.4}",
                bad * 100.0,
                max_bad * 100.0
            ));
        }
    }
    Ok(())
}

fn no_acne_at_grazing_light() -> Result<(), String> {
    for (scale, offset) in [
        (1e-4f32, Vec3::ZERO),
        (1.0, Vec3::ZERO),
        (1e6, Vec3::ZERO),
        (1.0, Vec3::splat(1e3)),
        (1e6, Vec3::new(1e9, -1e9, 1e9)),
    ] {
        let at = |p: Vec3| p * scale + offset;
        let mut s = empty_scene(at(Vec3::new(0.0, 3.0, 6.0)), at(Vec3::new(0.0, 0.0, -2.0)), 32, 24);
        let floor = add_material(&mut s, "floor", diffuse(0.8));
        // A tessellated floor, so shadow rays also pass over shared edges of neighbouring triangles.
        add_geometry(&mut s, &shapes::checkerboard(at(Vec3::ZERO), 20.0 * scale, 16), floor);
        s.geometry.material_of.iter_mut().for_each(|m| *m = floor);
        // The light just above the far edge: shadow rays leave the floor at 1 to 10 degrees.
        s.lights.push(
            PointLight { position: at(Vec3::new(0.0, 0.6, -12.0)), intensity: Vec3::splat(50.0 * scale * scale) }
                .into(),
        );
        // Sky pixels get a little background, so a pixel that is exactly black is a floor point whose only light
        // was shadowed: by the floor itself.
        s.background = Vec3::splat(0.01);
        let out = render_everywhere(&s)?;
        let dark = out.image.rgb.chunks(3).filter(|p| p[0] <= 0.0).count();
        if dark > 0 {
            return Err(format!("scale {scale} at {offset}: {dark} floor pixels self-shadowed"));
        }
    }
    Ok(())
}

/// A white furnace: no lights, background 1, lossless glass, cutoff 1e-6, depth 50. Every path ends in the
/// background, so every pixel is `sum of path weights`, which is 1 when Fresnel splits conserve energy, minus what
/// the cutoff and the depth limit prune. Checks that no pixel exceeds `1 + 1e-4` (energy never increases) and that
/// the image's mean is at least `1 - lost`. Single pixels may lose more: a ray entering a faceted sphere at the
/// silhouette is trapped by TIR far beyond depth 50 (a whispering-gallery path), which is physics, not error.
fn furnace(mut s: Scene, lost: f32, label: &str) -> Result<(), String> {
    s.background = Vec3::ONE;
    s.tree.cutoff = 1e-6;
    s.tree.max_depth = 50;
    let out = render_everywhere(&s)?;
    let (lo, hi) = out.image.rgb.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), &c| (lo.min(c), hi.max(c)));
    if hi > 1.0 + 1e-4 {
        return Err(format!("{label}: energy increased, a pixel is {hi} (> 1 + 1e-4)"));
    }
    let mean = out.image.rgb.iter().sum::<f32>() / out.image.rgb.len() as f32;
    if mean < 1.0 - lost || lo.is_nan() {
        return Err(format!("{label}: mean {mean} (darkest pixel {lo}), more than {lost} of the energy lost"));
    }
    Ok(())
}

fn grazing_glass_slab() -> Result<(), String> {
    // The camera looks along the slab's top face at a few degrees above it: incidence up to ~89 degrees.
    let mut s = empty_scene(Vec3::new(0.0, 0.05, 6.0), Vec3::new(0.0, 0.0, 0.0), 24, 16);
    s.camera.fov_y = 6.0;
    let g = add_material(&mut s, "glass", glass(1.5));
    add_box(&mut s, Vec3::new(-2.0, -0.2, -2.0), Vec3::new(2.0, 0.0, 2.0), g);
    // R + T = 1 per interface, so the image's mean is 1 within 1e-3 (what cutoff 1e-6 and depth 50 prune).
    furnace(s, 1e-3, "slab")?;
    // Fresnel and refraction must agree on where TIR starts: a refracted ray refused while R < 1 would lose 1 - R.
    // Sweep cos_i from 0 (grazing) through the critical angle, leaving dense glass (eta 1.5) and entering it.
    for (n1, n2) in [(1.5f32, 1.0f32), (1.0, 1.5), (2.4, 1.0)] {
        for k in 0..=20000u32 {
            let cos_i = k as f32 / 20000.0;
            let sin_i = (1.0 - cos_i * cos_i).max(0.0).sqrt();
            let d = Vec3::new(sin_i, -cos_i, 0.0);
            let n = Vec3::Y;
            let r = raystream::shade::fresnel_dielectric(-d.dot(n), n1, n2);
            let t = raystream::shade::refract(d, n, n1 / n2);
            if !(0.0..=1.0).contains(&r) {
                return Err(format!("R = {r} at cos_i {cos_i}, n {n1} -> {n2}"));
            }
            if t.is_none() && r != 1.0 {
                return Err(format!("refraction refused but R = {r} < 1 at cos_i {cos_i}, n {n1} -> {n2}"));
            }
            if let Some(t) = t {
                if !t.is_finite() || (t.length() - 1.0).abs() > 1e-5 {
                    return Err(format!("refracted direction {t} at cos_i {cos_i}"));
                }
            }
        }
    }
    Ok(())
}

fn total_internal_reflection() -> Result<(), String> {
    let mut s = empty_scene(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, 24, 24);
    let g = add_material(&mut s, "dense glass", glass(2.4));
    add_geometry(&mut s, &shapes::icosphere(Vec3::ZERO, 1.0, 2), g);
    // Faceted sphere of diamond-like glass: rays are trapped by TIR for many bounces; the depth limit may eat up to
    // a few percent, but nothing may be created.
    furnace(s, 0.03, "sphere")?;
    let mut s = empty_scene(Vec3::new(0.3, 0.4, 4.0), Vec3::ZERO, 24, 24);
    let g = add_material(&mut s, "prism", glass(1.7));
    let (a, b, c) = (Vec3::new(-1.0, -0.8, 0.0), Vec3::new(1.0, -0.8, 0.0), Vec3::new(0.0, 0.9, 0.0));
    let dz = Vec3::new(0.0, 0.0, -1.5);
    add_triangle(&mut s, [a, b, c], g);
    add_triangle(&mut s, [a + dz, c + dz, b + dz], g);
    add_quad(&mut s, [a, a + dz, b + dz, b], g);
    add_quad(&mut s, [b, b + dz, c + dz, c], g);
    add_quad(&mut s, [c, c + dz, a + dz, a], g);
    furnace(s, 0.05, "prism")
}

fn nested_dielectrics() -> Result<(), String> {
    let mut s = empty_scene(Vec3::new(0.0, 0.5, 4.0), Vec3::ZERO, 24, 24);
    let outer = add_material(&mut s, "outer", glass(1.5));
    let inner = add_material(&mut s, "inner", glass(1.9));
    add_geometry(&mut s, &shapes::icosphere(Vec3::ZERO, 1.0, 2), outer);
    add_geometry(&mut s, &shapes::icosphere(Vec3::ZERO, 0.5, 2), inner);
    furnace(s, 0.05, "glass in glass")?;
    // A glass with walls 0.1 thick and liquid filling it up to 0.6, touching the inner walls and floor.
    let mut s = empty_scene(Vec3::new(0.0, 1.5, 4.0), Vec3::new(0.0, 0.4, 0.0), 24, 24);
    let glass_m = add_material(&mut s, "glass", glass(1.5));
    let water = add_material(&mut s, "water", glass(1.33));
    add_box(&mut s, Vec3::new(-0.6, 0.0, -0.6), Vec3::new(0.6, 1.0, 0.6), glass_m);
    add_box(&mut s, Vec3::new(-0.5, 0.1, -0.5), Vec3::new(0.5, 1.0, 0.5), glass_m);
    add_box(&mut s, Vec3::new(-0.5, 0.1, -0.5), Vec3::new(0.5, 0.6, 0.5), water);
    furnace(s, 0.05, "liquid in glass")
}

/// The white furnace of [`furnace`] for a scene, with the render returned.
fn furnace_render(mut s: Scene) -> Result<RenderOutput, String> {
    s.background = Vec3::ONE;
    s.tree.cutoff = 1e-6;
    s.tree.max_depth = 50;
    render_everywhere(&s)
}

fn smooth_spheres() -> Result<(), String> {
    // A coarse smooth mirror sphere (80 facets, normals up to 20 degrees off them) with an emitter sealed inside, in
    // a white furnace. A reflection leaves its facet's plane, and nothing convex is hit again from there: every
    // ray hitting the mirror reflects exactly once and escapes, so every pixel is exactly 1 (fixed point), the
    // reflection rays are exactly the camera rays that hit, and none of them hits anything. A ray sent into the
    // mirror would hit it again, or get inside and see the emitter or be trapped there.
    let mut s = empty_scene(Vec3::new(0.0, 0.0, 3.2), Vec3::ZERO, 48, 48);
    s.camera.fov_y = 45.0;
    let m = add_material(&mut s, "mirror", mirror(1.0));
    let hot = add_material(
        &mut s,
        "emitter",
        Material::Phong(Phong {
            kd: Vec3::ZERO,
            ks: Vec3::ZERO,
            ns: 1.0,
            kr: Vec3::ZERO,
            emission: Vec3::splat(100.0),
        }),
    );
    let sphere = shapes::icosphere(Vec3::ZERO, 1.0, 1);
    if !sphere.has_shading_normals() {
        return Err("the icosphere has no shading normals".into());
    }
    s.geometry.append(&sphere, |_| m);
    let mut core = shapes::icosphere(Vec3::ZERO, 0.3, 1);
    core.flatten();
    s.geometry.append(&core, |_| hot);
    let out = furnace_render(s)?;
    if let Some(c) = out.image.rgb.iter().find(|c| (**c - 1.0).abs() > 1e-6) {
        return Err(format!("mirror: a pixel is {c}, not 1: a ray went into the mirror"));
    }
    let by_type = out.stats.by_type();
    let (primary, reflection) = (by_type[RayType::Primary.index()], by_type[RayType::Reflection.index()]);
    if primary.hits == 0 || reflection.rays != primary.hits || reflection.hits != 0 {
        return Err(format!(
            "mirror: {} camera rays hit, {} reflections spawned, {} of them hit the mirror again",
            primary.hits, reflection.rays, reflection.hits
        ));
    }

    // Smooth glass, coarse and dense: Fresnel splits with the shading normal still sum to 1, and mirroring a
    // direction across the facet changes no weight, so the furnace holds as for faceted glass.
    for (level, ior) in [(1, 1.5), (2, 2.4)] {
        let mut s = empty_scene(Vec3::new(0.0, 0.3, 4.0), Vec3::ZERO, 32, 32);
        let g = add_material(&mut s, "glass", glass(ior));
        s.geometry.append(&shapes::icosphere(Vec3::ZERO, 1.0, level), |_| g);
        furnace(s, 0.03, &format!("smooth glass, level {level}, ior {ior}"))?;
    }

    // The smoothing reaches the image: a diffuse level-2 sphere lit from the camera's side. Flat, neighbouring
    // pixels jump where they straddle a facet edge; smooth, the lit disc varies gradually.
    let lit = |smooth: bool| -> Result<f32, String> {
        let mut s = empty_scene(Vec3::new(0.0, 0.0, 4.0), Vec3::ZERO, 64, 64);
        s.camera.fov_y = 32.0;
        let d = add_material(&mut s, "white", diffuse(0.8));
        let mut sphere = shapes::icosphere(Vec3::ZERO, 1.0, 2);
        if !smooth {
            sphere.flatten();
        }
        s.geometry.append(&sphere, |_| d);
        s.lights.push(PointLight { position: Vec3::new(1.0, 1.0, 6.0), intensity: Vec3::splat(40.0) }.into());
        let out = render_everywhere(&s)?;
        let px = |x: usize, y: usize| out.image.rgb[3 * (y * 64 + x)];
        let mut jump = 0.0f32;
        for y in 16..48 {
            for x in 16..47 {
                if px(x, y) > 0.0 && px(x + 1, y) > 0.0 {
                    jump = jump.max((px(x, y) - px(x + 1, y)).abs());
                }
            }
        }
        Ok(jump)
    };
    let (flat, smooth) = (lit(false)?, lit(true)?);
    if smooth * 3.0 > flat {
        return Err(format!("diffuse sphere: largest step between neighbours {smooth} smooth, {flat} flat"));
    }
    Ok(())
}

fn offsets_near_rotated_edges() -> Result<(), String> {
    use raystream::spawn::offset_origin_scaled;
    // A unit cube turned about two axes, far enough from the origin that the three coordinates differ in ULP size.
    for (center, rotation) in [
        (Vec3::new(0.9, 0.45, -3.6), glam::Quat::from_rotation_y(0.52)),
        (Vec3::new(-1.0, 0.4, -3.6), glam::Quat::from_rotation_y(0.52) * glam::Quat::from_rotation_x(0.3)),
        (Vec3::new(120.0, 3.0, -0.7), glam::Quat::from_rotation_z(0.9) * glam::Quat::from_rotation_y(0.2)),
    ] {
        let face_normals = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z].map(|n| rotation * n);
        // Signed distance (in double precision) from the plane of face k, negative inside.
        let distance = |p: Vec3, k: usize| {
            let (n, q) = (face_normals[k].as_dvec3(), (center + 0.5 * face_normals[k]).as_dvec3());
            (p.as_dvec3() - q).dot(n)
        };
        for (a, &na) in face_normals.iter().enumerate() {
            for (b, &nb) in face_normals.iter().enumerate() {
                if na.dot(nb).abs() > 0.5 {
                    continue;
                }
                // Points on face a, `gap` in from its edge with face b, along that edge: from a few ULPs of the
                // coordinates (below which the point itself rounds across the edge) to the per-coordinate offset's
                // 256 ULPs.
                let along = na.cross(nb);
                let big = (center.abs() + Vec3::splat(0.87)).max_element();
                let ulp = f32::from_bits(big.to_bits() + 1) - big;
                for gap in [8.0, 32.0, 128.0, 256.0].map(|k| k * ulp) {
                    for k in 0..16 {
                        let p = center + 0.5 * na + (0.5 - gap) * nb + (k as f32 / 16.0 - 0.47) * along;
                        if distance(p, b) >= 0.0 {
                            continue; // rounding put the point itself outside: nothing to ask of the offset
                        }
                        let inside = offset_origin_scaled(p, -na, 4.0);
                        let outside = offset_origin_scaled(p, na, 4.0);
                        if distance(inside, a) >= 0.0 || distance(outside, a) <= 0.0 {
                            return Err(format!("{p} offset to the wrong side of its own face"));
                        }
                        if distance(inside, b) >= 0.0 {
                            return Err(format!(
                                "{p}, {gap} from the edge of faces {a} and {b} (box at {center}): offset inward to \
                                 {inside}, {:.2e} outside face {b}",
                                distance(inside, b)
                            ));
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

fn degenerate_and_slivers() -> Result<(), String> {
    // Kernels on slivers: a fan of ever thinner triangles, rays through and beside them.
    let mut tris = Vec::new();
    for k in 0..20 {
        let w = 10f32.powi(-k);
        tris.push([Vec3::new(-1.0, k as f32, 0.0), Vec3::new(1.0, k as f32, 0.0), Vec3::new(0.0, k as f32 + w, 0.0)]);
    }
    tris.push([Vec3::ZERO, Vec3::ZERO, Vec3::ONE]); // repeated vertex
    tris.push([Vec3::ZERO, Vec3::ONE, Vec3::splat(2.0)]); // collinear
    tris.push([Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)]); // NaN corner
    let mut rays = Vec::new();
    for k in 0..20 {
        for dy in [0.0f32, 1e-8, 1e-6, 1e-3, 0.5] {
            rays.push(ray(Vec3::new(0.0, k as f32 + dy, 2.0), Vec3::new(0.0, 0.0, -1.0)));
        }
    }
    rays.push(ray(Vec3::new(0.5, 0.5, 0.5) + Vec3::new(1.0, -1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0)));
    all_kernels(&tris, &rays)?;
    let bvh = Bvh::build(&tris);
    // The thinnest slivers round to zero area in f32 (their apex equals the base's y) and must be counted too.
    let expected = tris.iter().filter(|t| raystream::bvh::is_degenerate(t)).count();
    if expected < 3 || bvh.stats().degenerate != expected {
        return Err(format!("BVH counted {} degenerate triangles, expected {expected}", bvh.stats().degenerate));
    }
    // Rendering: degenerate triangles in a scene go nowhere near the film.
    let mut s = contact_scene(1.0, Vec3::ZERO);
    let m = 0;
    add_triangle(&mut s, [Vec3::new(0.0, 0.5, 1.0); 3], m);
    add_triangle(&mut s, [Vec3::new(0.0, 0.5, 1.0), Vec3::new(1.0, 0.5, 1.0), Vec3::new(2.0, 0.5, 1.0)], m);
    add_triangle(&mut s, [Vec3::new(-1.0, 0.2, 1.0), Vec3::new(1.0, 0.2, 1.0), Vec3::new(0.0, 0.2 + 1e-7, 1.0)], m);
    let renderer = Renderer::new(&s).map_err(|e| e.to_string())?;
    if renderer.bvh().stats().degenerate != 2 {
        return Err(format!(
            "renderer's BVH counted {} degenerate triangles, expected 2",
            renderer.bvh().stats().degenerate
        ));
    }
    render_everywhere(&s)?;
    // NaN coordinates in a file are an error at load, not a silent drop.
    let dir = std::env::temp_dir().join(format!("raystream-hard-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let obj = dir.join("nan.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n").map_err(|e| e.to_string())?;
    let loaded = raystream::scene::load_scene(&obj);
    let _ = std::fs::remove_dir_all(&dir);
    match loaded {
        Err(_) => Ok(()),
        Ok(s) => Err(format!("an OBJ with a NaN coordinate loaded ({} triangles)", s.geometry.len())),
    }
}

fn deep_stacked_glass() -> Result<(), String> {
    // Twenty glass plates between two mirrors: every ray is split at every interface and the transmitted chain
    // reaches the depth limit of 50.
    let mut s = empty_scene(Vec3::new(0.1, 0.1, 0.0), Vec3::new(0.0, 0.0, -1.0), 16, 16);
    let m = add_material(&mut s, "mirror", mirror(0.999));
    let g = add_material(&mut s, "glass", glass(1.5));
    let wall =
        |z: f32| [Vec3::new(-9.0, -9.0, z), Vec3::new(9.0, -9.0, z), Vec3::new(9.0, 9.0, z), Vec3::new(-9.0, 9.0, z)];
    add_quad(&mut s, wall(-12.0), m);
    add_quad(&mut s, wall(12.0), m);
    for k in 0..20 {
        let z = -1.0 - 0.5 * k as f32;
        add_box(&mut s, Vec3::new(-3.0, -3.0, z - 0.1), Vec3::new(3.0, 3.0, z), g);
    }
    s.lights.push(PointLight { position: Vec3::new(0.0, 2.0, 0.0), intensity: Vec3::ONE }.into());
    s.tree.max_depth = 50;
    s.tree.cutoff = 1e-3;
    let out = render_everywhere(&s)?;
    if out.stats.max_depth_reached() != Some(50) {
        return Err(format!("deepest bounce {:?}, expected 50", out.stats.max_depth_reached()));
    }
    let bound = QueueSet::bound(50, 3, RenderOptions::default().queue_capacity) as u64;
    if out.stats.peak_rays_in_flight > bound {
        return Err(format!("{} rays in flight, bound {bound}", out.stats.peak_rays_in_flight));
    }
    Ok(())
}

/// Plain (unpadded) slab tests are measurably worse on exactly this input: rays aimed at the corners of boxes in a
/// grid meet node boxes on their boundary, where rounding decides. Conservative tests agree with brute force on every
/// ray (checked above); this counts how often plain tests do not, to back the claim in docs/accuracy.md.
#[test]
fn plain_box_tests_lose_grazing_hits_that_conservative_ones_keep() {
    let mut tris = Vec::new();
    for i in 0..8 {
        for j in 0..8 {
            let g = shapes::cuboid(Vec3::new(i as f32 * 1.37, j as f32 * 0.91, 0.0), Vec3::new(0.7, 0.3, 0.45));
            tris.extend(g.triangles());
        }
    }
    let bvh = Bvh::build(&tris);
    let plain = IntersectionTests { triangle: TriangleTest::Watertight, boxes: BoxTest::Plain };
    let mut rays = Vec::new();
    let mut seed = 12345u32;
    let mut rnd = move || {
        seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
        (seed >> 8) as f32 / (1u32 << 24) as f32
    };
    for t in &tris {
        for v in t {
            let o = Vec3::new(rnd() * 40.0 - 20.0, rnd() * 40.0 - 20.0, rnd() * 40.0 - 20.0);
            rays.push(ray(o, *v - o));
        }
    }
    let mut lost = 0;
    for r in &rays {
        let reference = brute_force_intersect(&tris, r, TriangleTest::Watertight);
        let c = bvh.intersect(r);
        assert_eq!((c.t.to_bits(), c.prim), (reference.t.to_bits(), reference.prim), "conservative, {r:?}");
        let p = bvh.intersect_with(r, plain, None);
        lost += ((p.t.to_bits(), p.prim) != (reference.t.to_bits(), reference.prim)) as usize;
    }
    // 244 of 2304 rays on this input when written; any loss at all is the point.
    assert!(lost > 0, "plain box tests agreed with brute force on all {} corner-aimed rays", rays.len());
}
