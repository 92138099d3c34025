//! The hard-case suite: inputs that break naive ray tracers, each with why it is hard and what failure it guards
//! against. Every case runs in every kernel (single ray; packets of 2x2, 4x4, 8x8 and 16x16) and, where it renders,
//! with every assembly policy; a failure is reported with the case's name.

mod common;

use common::*;
use glam::Vec3;
use raystream::bvh::{brute_force_intersect, brute_force_occluded, Bvh, TriangleTest};
use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::queue::QueueSet;
use raystream::ray::{Hit, Ray};
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::scene::{shapes, Geometry, PointLight, Scene};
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

/// Traces `rays` in every kernel and checks that all agree bit for bit with brute force, closest hit and occlusion.
/// Returns the hits.
fn all_kernels(tris: &[[Vec3; 3]], rays: &[Ray]) -> Result<Vec<Hit>, String> {
    let bvh = Bvh::build(tris);
    let reference: Vec<Hit> = rays.iter().map(|r| brute_force_intersect(tris, r, TriangleTest::Watertight)).collect();
    let ref_occ: Vec<bool> = rays.iter().map(|r| brute_force_occluded(tris, r, TriangleTest::Watertight)).collect();
    let mut kernels = vec![(Kernel::Single, 1)];
    kernels.extend(PACKETS.iter().map(|&p| (Kernel::Packet, p)));
    for (kernel, packet) in kernels {
        let hits = trace_closest(&bvh, rays, kernel, packet, 1).map_err(|e| e.to_string())?;
        let occ = trace_occluded(&bvh, rays, kernel, packet, 1).map_err(|e| e.to_string())?;
        for (i, ray) in rays.iter().enumerate() {
            let (h, r) = (hits[i], reference[i]);
            if h.t.is_nan() {
                return Err(format!("{kernel:?} x{packet}: NaN t for {ray:?}"));
            }
            if h.t.to_bits() != r.t.to_bits() || h.prim != r.prim {
                return Err(format!("{kernel:?} x{packet}: {h:?}, brute force {r:?}, for {ray:?}"));
            }
            if occ[i] != ref_occ[i] || occ[i] != r.is_hit() {
                return Err(format!("{kernel:?} x{packet}: occluded {} but hit {:?} for {ray:?}", occ[i], r));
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

// ---- rendering cases ---------------------------------------------------------------------------------------------

/// Every policy with every camera packet (1x1 runs the single-ray kernel throughout, the others the packet
/// kernel); checks the images agree bit for bit, that nothing non-finite reached the film, and returns one render.
fn render_everywhere(scene: &Scene) -> Result<RenderOutput, String> {
    let renderer = Renderer::new(scene).map_err(|e| e.to_string())?;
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
    s.lights.push(PointLight { position: at(Vec3::new(1.0, 3.0, 2.0)), intensity: Vec3::splat(20.0 * scale * scale) });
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
        s.lights.push(PointLight {
            position: at(Vec3::new(0.0, 0.6, -12.0)),
            intensity: Vec3::splat(50.0 * scale * scale),
        });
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
    s.lights.push(PointLight { position: Vec3::new(0.0, 2.0, 0.0), intensity: Vec3::ONE });
    s.tree.max_depth = 50;
    s.tree.cutoff = 1e-3;
    let out = render_everywhere(&s)?;
    if out.stats.max_depth_reached() != Some(50) {
        return Err(format!("deepest bounce {:?}, expected 50", out.stats.max_depth_reached()));
    }
    let bound = QueueSet::bound(50, RenderOptions::default().queue_capacity) as u64;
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
    let conservative = Bvh::build(&tris);
    let plain = Bvh::build(&tris).with_box_test(raystream::bvh::BoxTest::Plain);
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
        let c = conservative.intersect(r);
        assert_eq!((c.t.to_bits(), c.prim), (reference.t.to_bits(), reference.prim), "conservative, {r:?}");
        let p = plain.intersect(r);
        lost += ((p.t.to_bits(), p.prim) != (reference.t.to_bits(), reference.prim)) as usize;
    }
    // 244 of 2304 rays on this input when written; any loss at all is the point.
    assert!(lost > 0, "plain box tests agreed with brute force on all {} corner-aimed rays", rays.len());
}
