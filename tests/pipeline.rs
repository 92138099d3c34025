//! The pipeline end to end: images are identical whatever the policy, packet size, thread count, tile size and
//! queue capacity; a policy that breaks its contract stops the render; the work counters of a hand-countable
//! render are exact; the queue bound holds; analytic scenes give the radiance the formulas say.

mod common;

use bumpalo::collections::Vec as BVec;
use common::*;
use glam::Vec3;
use raystream::generate::PacketShape;
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::queue::QueueSet;
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::shade::fresnel_dielectric;
use raystream::stream::{Packet, RayStream, RayType};
use raystream::traverse::Kernel;

fn options(packet: u32, threads: usize) -> RenderOptions {
    RenderOptions { packet: PacketShape::new(packet, packet).unwrap(), threads, ..RenderOptions::default() }
}

/// Renders with `policy` and `opts` and checks the image is `reference`'s bit for bit, from the same rays.
fn assert_same_render(renderer: &Renderer, reference: &RenderOutput, policy: Policy, opts: &RenderOptions) {
    let out = renderer.render(&policy, opts).unwrap();
    let same = out.image.rgb.iter().zip(&reference.image.rgb).all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "image differs: {policy:?}, {opts:?}");
    assert_eq!(out.stats.total_rays(), reference.stats.total_rays(), "{policy:?}, {opts:?}");
}

#[test]
fn image_is_identical_across_policies_packet_sizes_and_threads() {
    let mut scene = mixed_scene(48, 40);
    scene.image.spp = 2;
    let renderer = Renderer::new(&scene).unwrap();
    let reference = renderer.render(&Policy::Single, &options(1, 1)).unwrap();
    assert!(reference.stats.max_depth_reached().unwrap() > 3);
    for policy in Policy::ALL {
        for packet in [1, 2, 4, 8, 16] {
            for threads in [1, 2] {
                assert_same_render(&renderer, &reference, policy, &options(packet, threads));
            }
        }
    }
}

#[test]
fn image_is_identical_across_tile_sizes_and_queue_capacities() {
    let mut scene = mixed_scene(48, 40);
    scene.image.spp = 2;
    let renderer = Renderer::new(&scene).unwrap();
    let reference = renderer.render(&Policy::RayType, &options(4, 1)).unwrap();
    // Tiles that divide the image and tiles that leave ragged edges (13, 48 > 40); queues from exactly one tile
    // (batches cut mid-bounce, shadow queues flushed often) to far more than the image.
    for (tile_size, queue_capacity) in [(8, 64), (13, 169), (16, 4096), (32, 1024), (48, 2304)] {
        for policy in Policy::ALL {
            for (packet, threads) in [(1, 1), (4, 2), (8, 1)] {
                if queue_capacity < packet * packet {
                    continue;
                }
                let opts = RenderOptions { tile_size, queue_capacity, ..options(packet as u32, threads) };
                assert_same_render(&renderer, &reference, policy, &opts);
            }
        }
    }
}

/// Policies that break the [`AssemblyPolicy`] contract in each way it can be broken.
enum Broken {
    /// Leaves the batch's last ray out of every packet.
    DropsLast,
    /// Puts the first ray in two packets.
    Doubles,
    /// Makes one packet of the whole batch, whatever `max_packet` says.
    TooLong,
    /// A packet reaching past the batch.
    PastTheEnd,
    /// Removes a ray from the batch.
    Shrinks,
}

impl AssemblyPolicy for Broken {
    fn name(&self) -> &str {
        "broken"
    }

    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>) {
        let n = rays.len() as u32;
        match self {
            Broken::DropsLast => raystream::policy::chunks(rays.len() - 1, max_packet, packets),
            Broken::Doubles => {
                raystream::policy::chunks(rays.len(), max_packet, packets);
                packets.push(Packet { start: 0, len: 1 });
            }
            Broken::TooLong => packets.push(Packet { start: 0, len: n }),
            Broken::PastTheEnd => packets.push(Packet { start: n - 1, len: 2 }),
            Broken::Shrinks => {
                rays.truncate(rays.len() - 1);
                raystream::policy::chunks(rays.len(), max_packet, packets);
            }
        }
    }
}

#[test]
fn a_policy_breaking_its_contract_stops_the_render_with_an_error() {
    let renderer = Renderer::new(&mixed_scene(16, 16)).unwrap();
    for (policy, says) in [
        (Broken::DropsLast, "is in no packet"),
        (Broken::Doubles, "ray 0 of"),
        (Broken::TooLong, "outside 1..=16"),
        (Broken::PastTheEnd, "runs past the batch"),
        (Broken::Shrinks, "rays may move, not come or go"),
    ] {
        let err = renderer.render(&policy, &options(4, 1)).expect_err("a broken policy must not render");
        let msg = err.to_string();
        assert!(
            msg.starts_with("assembly policy 'broken' broke its contract: ") && msg.contains(says),
            "unclear message: {msg}"
        );
        assert!(msg.contains("rays at depth"), "the message names the batch: {msg}");
    }
}

/// One triangle filling the view, no lights, nothing reflective: only camera rays are traced, each hits, and the
/// BVH is one leaf. Every counter is known: per ray one box test (the root) and one triangle test; a packet visits
/// one node with all its rays, tests the root box with its first ray, and the triangle with every ray. A 4x4
/// packet straddles the view axis (directions of mixed signs), so each further group of four rays has its own box
/// test (by its first ray, which hits) before its triangle tests: 1 + 3 per packet. (The packet kernel's counts;
/// the wide kernel's follow.) The wide tree is a root whose one child is the leaf: per ray one box test (that
/// child's box) and one triangle test, and no packet visits, whatever the packet size.
#[test]
fn work_counters_of_a_one_triangle_render_are_exact() {
    let mut s = empty_scene(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, 4, 4);
    let m = add_material(&mut s, "matte", diffuse(0.5));
    add_triangle(&mut s, [Vec3::new(-50.0, -50.0, 0.0), Vec3::new(50.0, -50.0, 0.0), Vec3::new(0.0, 50.0, 0.0)], m);
    s.image.spp = 2;
    let renderer = Renderer::new(&s).unwrap();
    assert_eq!(renderer.bvh().stats().nodes, 1);
    let rays = 4 * 4 * 2;
    for (packet, policy) in [(1u32, Policy::Single), (2, Policy::RayType), (4, Policy::Runs)] {
        let opts = RenderOptions { count_work: true, kernel: Kernel::Packet, ..options(packet, 1) };
        let out = renderer.render(&policy, &opts).unwrap();
        let p = out.stats.by_type()[RayType::Primary.index()];
        let packets = rays / (packet * packet) as u64;
        assert_eq!((p.rays, p.hits, p.packets), (rays, rays, packets), "packet {packet}");
        assert_eq!(p.prim_tests, rays, "packet {packet}");
        if packet == 1 {
            assert_eq!((p.box_tests, p.packet_nodes, p.active_lanes, p.lane_slots), (rays, 0, 0, 0));
        } else {
            let groups = (packet * packet / 4) as u64;
            let counts = (p.box_tests, p.packet_nodes, p.active_lanes, p.lane_slots);
            assert_eq!(counts, (packets * groups, packets, rays, rays), "packet {packet}");
        }
        assert_eq!(out.stats.total_rays(), rays, "nothing but camera rays");
        let wide = renderer.render(&policy, &RenderOptions { kernel: Kernel::Wide, ..opts }).unwrap();
        let w = wide.stats.by_type()[RayType::Primary.index()];
        assert_eq!((w.rays, w.hits, w.packets), (rays, rays, packets), "wide, packet {packet}");
        let counts = (w.box_tests, w.prim_tests, w.packet_nodes, w.active_lanes, w.lane_slots);
        assert_eq!(counts, (rays, rays, 0, 0, 0), "wide, packet {packet}");
        assert_eq!(wide.image.rgb, out.image.rgb, "wide, packet {packet}");
    }
}

#[test]
fn no_pixel_is_nan_or_inf() {
    let scene = mixed_scene(64, 48);
    let out = Renderer::new(&scene).unwrap().render(&Policy::RayType, &options(8, 2)).unwrap();
    assert!(out.image.rgb.iter().all(|c| c.is_finite() && *c >= 0.0));
    assert_eq!(out.stats.rejected_contributions, 0);
    assert!(out.image.rgb.iter().any(|&c| c > 0.0));
}

#[test]
fn rays_in_flight_stay_within_the_queue_bound_on_a_deep_glass_scene() {
    // Two facing mirrors with a glass slab between them: the ray tree goes as deep as max depth allows.
    let mut s = empty_scene(Vec3::new(0.3, 0.2, 0.0), Vec3::new(0.0, 0.0, -1.0), 32, 32);
    let m = add_material(&mut s, "mirror", mirror(0.999));
    let g = add_material(&mut s, "glass", glass(1.5));
    let wall =
        |z: f32| [Vec3::new(-9.0, -9.0, z), Vec3::new(9.0, -9.0, z), Vec3::new(9.0, 9.0, z), Vec3::new(-9.0, 9.0, z)];
    add_quad(&mut s, wall(-2.0), m);
    add_quad(&mut s, wall(2.0), m);
    add_box(&mut s, Vec3::new(-1.0, -1.0, -0.6), Vec3::new(1.0, 1.0, -0.4), g);
    s.lights.push(raystream::scene::PointLight { position: Vec3::new(0.0, 1.5, 0.0), intensity: Vec3::ONE }.into());
    s.tree.max_depth = 50;
    // Every glass interface splits a ray in two; the default cutoff keeps the tree finite, while the transmitted
    // chain (0.96 per interface) still reaches depth 50.
    let opts = RenderOptions { queue_capacity: 1024, tile_size: 32, ..options(8, 1) };
    let out = Renderer::new(&s).unwrap().render(&Policy::RayType, &opts).unwrap();
    assert_eq!(out.stats.max_depth_reached(), Some(50), "the scene should reach max depth");
    let bound = QueueSet::bound(50, 3, 1024) as u64;
    assert!(out.stats.peak_rays_in_flight <= bound, "{} > {bound}", out.stats.peak_rays_in_flight);
    let refractions: u64 = out.stats.by_type()[RayType::Refraction.index()].rays;
    assert!(refractions > 0);
}

#[test]
fn diffuse_plane_under_a_point_light_has_the_analytic_radiance() {
    // Camera straight down at the centre of a 3x3 image; the light is 2 units above the plane's centre.
    let mut s = empty_scene(Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, 0.0), 3, 3);
    s.camera.up = Vec3::Z;
    let m = add_material(&mut s, "plane", diffuse(0.5));
    add_quad(
        &mut s,
        [Vec3::new(-5.0, 0.0, -5.0), Vec3::new(-5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, -5.0)],
        m,
    );
    let intensity = 3.0;
    s.lights.push(
        raystream::scene::PointLight { position: Vec3::new(0.0, 2.0, 0.0), intensity: Vec3::splat(intensity) }.into(),
    );
    let out = Renderer::new(&s).unwrap().render(&Policy::RayType, &options(1, 1)).unwrap();
    let expected = 0.5 / std::f32::consts::PI * intensity / 4.0;
    let got = out.image.pixel(1, 1);
    for c in got.to_array() {
        assert!((c - expected).abs() < 1e-5 * expected, "got {c}, expected {expected}");
    }
}

#[test]
fn fresnel_matches_known_values() {
    assert!((fresnel_dielectric(1.0, 1.0, 1.5) - 0.04).abs() < 1e-6);
    assert!((fresnel_dielectric(1.0, 1.5, 1.0) - 0.04).abs() < 1e-6);
    assert_eq!(fresnel_dielectric(0.1, 1.5, 1.0), 1.0, "total internal reflection");
    assert!((fresnel_dielectric(0.0, 1.0, 1.5) - 1.0).abs() < 1e-6, "grazing incidence reflects everything");
}

/// A glass slab in front of a black wall, under a uniform white sky, seen head on: the pixel is the slab's total
/// reflectance, `2F / (1 + F)` summed over internal reflections; with the wall removed, reflected plus transmitted
/// energy is 1.
#[test]
fn glass_slab_reflects_and_transmits_as_fresnel_says() {
    for with_wall in [true, false] {
        let mut s = empty_scene(Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, 0.0), 3, 3);
        s.camera.fov_y = 1.0;
        s.background = Vec3::ONE;
        s.tree.cutoff = 0.0;
        let g = add_material(&mut s, "glass", glass(1.5));
        add_box(&mut s, Vec3::new(-3.0, -3.0, -0.5), Vec3::new(3.0, 3.0, 0.5), g);
        if with_wall {
            let black = add_material(&mut s, "black", diffuse(0.0));
            add_quad(
                &mut s,
                [
                    Vec3::new(-9.0, -9.0, -2.0),
                    Vec3::new(9.0, -9.0, -2.0),
                    Vec3::new(9.0, 9.0, -2.0),
                    Vec3::new(-9.0, 9.0, -2.0),
                ],
                black,
            );
        }
        let out = Renderer::new(&s).unwrap().render(&Policy::RayType, &options(1, 1)).unwrap();
        let f = fresnel_dielectric(1.0, 1.0, 1.5);
        let expected = if with_wall { 2.0 * f / (1.0 + f) } else { 1.0 };
        let got = out.image.pixel(1, 1).x;
        assert!((got - expected).abs() < 1e-4, "wall {with_wall}: got {got}, expected {expected}");
    }
}

#[test]
fn shipped_scenes_are_identical_across_policies_packet_sizes_and_threads() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    for mut scene in
        [raystream::scene::default_scene(), raystream::scene::load_scene(&dir.join("glass_and_metal.toml")).unwrap()]
    {
        scene.image.width = 80;
        scene.image.height = 60;
        let renderer = Renderer::new(&scene).unwrap();
        let reference = renderer.render(&Policy::RayType, &options(8, 1)).unwrap();
        for policy in Policy::ALL {
            for packet in [1, 2, 4, 8, 16] {
                for threads in [1, 2] {
                    assert_same_render(&renderer, &reference, policy, &options(packet, threads));
                }
            }
        }
    }
}

#[test]
fn default_render_has_no_nan_or_inf_pixels() {
    let scene = raystream::scene::default_scene();
    let out = Renderer::new(&scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap();
    assert_eq!((out.image.width, out.image.height), (640, 480));
    assert!(out.image.rgb.iter().all(|c| c.is_finite() && *c >= 0.0), "a pixel is NaN, inf or negative");
    assert_eq!(out.stats.rejected_contributions, 0);
}

#[test]
fn glass_and_metal_drives_ray_depth_past_ten() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/glass_and_metal.toml");
    let mut scene = raystream::scene::load_scene(&path).unwrap();
    scene.image.width = 160;
    scene.image.height = 120;
    let out = Renderer::new(&scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap();
    assert!(out.stats.max_depth_reached().unwrap() > 10, "deepest bounce {:?}", out.stats.max_depth_reached());
}
