//! raystream against Embree 3 on identical rays: the closest hit's `t` **and triangle index**, and occlusion, ray by
//! ray, in the single-ray and the packet kernel.
//!
//! Needs the `embree` feature, which links Debian's libembree3 (`apt-get install libembree-dev`):
//!
//! ```text
//! cargo test --features embree --test trace_embree
//! ```
//!
//! Without the feature Cargo refuses to build this target and says which feature it needs; `.ci/run` runs it.
//!
//! - [`builtin_scenes_agree_with_embree`] needs nothing else: the embedded default scene and
//!   `scenes/glass_and_metal.toml` (built-in shapes only) go into Embree through the `embree` crate, and camera,
//!   reflection, diffuse, shadow and random rays are traced by both.
//! - [`conference_dump_agrees_with_embree`] compares with the answers `../shared/anchors/embree-rays` dumped for
//!   the conference room (`RAYSTREAM_EMBREE_RAYS=DIR`; `.ci/run` makes the dump when `../shared` is there). Unset,
//!   it fails and says how to make the dump; `RAYSTREAM_EMBREE_RAYS=skip` is the explicit opt-out.
//!
//! What counts as agreement, from the measurements on the conference room's 3.1 million rays (see
//! [`Tally::check`]): hit or miss agree, and on a hit the same triangle at `t` within `1e-4` relative (Embree's
//! single-precision `t` is that far off raystream's double-precision refinement on slivers). Two kinds of
//! disagreement are explained and allowed, up to 0.01% of a set: a *tie*, a different triangle at the same `t`
//! within `1e-6` relative (a shared edge or coincident faces, where each tracer's tie rule decides), and a *near
//! hit* that raystream's watertight test declines because `t` is inside its conservative error bound of the
//! origin, while Embree (and raystream's own Möller–Trumbore reference) accept it. Anything else fails the test.

use glam::Vec3;
use raystream::bvh::{brute_force_intersect, brute_force_occluded, Bvh, TriangleTest};
use raystream::ray::{Hit, Ray};
use raystream::rng::Pcg32;
use raystream::trace::{self, Kernel};
use std::path::{Path, PathBuf};

/// `t` of the same triangle agrees within this relative difference (absolute below 1), as `compare_hits.py`.
const T_REL: f32 = 1e-4;
/// Two different triangles hit at `t` this close (relative) are a tie. Measured ties on the conference room
/// differ by at most 1.5e-7.
const TIE_REL: f32 = 1e-6;
/// Largest share of a ray set allowed to disagree even when explained. Measured: 49 of 786,432 (0.0062%).
const MAX_EXPLAINED_SHARE: f64 = 1e-4;

fn close(a: f32, b: f32, rel: f32) -> bool {
    (a - b).abs() <= rel * b.abs().max(1.0)
}

/// Embree's answer agrees with ours.
fn same(ours: &Hit, theirs: &Hit) -> bool {
    match (ours.is_hit(), theirs.is_hit()) {
        (false, false) => true,
        (true, true) => ours.prim == theirs.prim && close(ours.t, theirs.t, T_REL),
        _ => false,
    }
}

/// The outcome of comparing one ray set.
#[derive(Default)]
struct Tally {
    rays: usize,
    ties: usize,
    near_hits: usize,
    unexplained: Vec<String>,
}

impl Tally {
    /// Compares closest hits; disagreements are classified against raystream's Möller–Trumbore reference.
    fn closest(tris: &[[Vec3; 3]], rays: &[Ray], ours: &[Hit], theirs: &[Hit]) -> Tally {
        assert_eq!((rays.len(), ours.len()), (theirs.len(), theirs.len()));
        let mut tally = Tally { rays: rays.len(), ..Tally::default() };
        for (i, ((ray, o), e)) in rays.iter().zip(ours).zip(theirs).enumerate() {
            if same(o, e) {
                continue;
            }
            if o.is_hit() && e.is_hit() && close(o.t, e.t, TIE_REL) {
                tally.ties += 1;
            } else if e.t < o.t && same(&brute_force_intersect(tris, ray, TriangleTest::MollerTrumbore), e) {
                tally.near_hits += 1;
            } else {
                tally.unexplained.push(format!("ray {i} {ray:?}: raystream {o:?}, Embree {e:?}"));
            }
        }
        tally
    }

    /// Compares occlusion answers the same way.
    fn occluded(tris: &[[Vec3; 3]], rays: &[Ray], ours: &[bool], theirs: &[bool]) -> Tally {
        assert_eq!((rays.len(), ours.len()), (theirs.len(), theirs.len()));
        let mut tally = Tally { rays: rays.len(), ..Tally::default() };
        for (i, ((ray, &o), &e)) in rays.iter().zip(ours).zip(theirs).enumerate() {
            if o == e {
                continue;
            }
            if e && brute_force_occluded(tris, ray, TriangleTest::MollerTrumbore) {
                tally.near_hits += 1;
            } else {
                tally.unexplained.push(format!("ray {i} {ray:?}: occluded for raystream {o}, for Embree {e}"));
            }
        }
        tally
    }

    /// Prints the tally and fails on any unexplained disagreement or more explained ones than allowed.
    fn check(&self, label: &str) {
        let explained = self.ties + self.near_hits;
        let share = explained as f64 / self.rays.max(1) as f64;
        eprintln!(
            "{label}: {} rays, {} ties, {} near hits declined ({:.4}%), {} unexplained",
            self.rays,
            self.ties,
            self.near_hits,
            100.0 * share,
            self.unexplained.len()
        );
        assert!(self.rays > 0, "{label}: no rays");
        let shown: Vec<&str> = self.unexplained.iter().take(10).map(String::as_str).collect();
        assert!(self.unexplained.is_empty(), "{label}: disagreements with Embree:\n{}", shown.join("\n"));
        assert!(share <= MAX_EXPLAINED_SHARE, "{label}: {explained} explained disagreements, {:.4}%", 100.0 * share);
    }
}

/// Traces `rays` in every kernel and compares each with Embree's answers.
fn compare_kernels(label: &str, tris: &[[Vec3; 3]], bvh: &Bvh, rays: &[Ray], closest: &[Hit], occluded: &[bool]) {
    for kernel in [Kernel::Single, Kernel::Packet, Kernel::Wide] {
        let hits = trace::trace_closest(bvh, rays, kernel, trace::DEFAULT_PACKET, 0).expect("valid packet size");
        Tally::closest(tris, rays, &hits, closest).check(&format!("{label}, closest, {kernel:?}"));
        let occ = trace::trace_occluded(bvh, rays, kernel, trace::DEFAULT_PACKET, 0).expect("valid packet size");
        Tally::occluded(tris, rays, &occ, occluded).check(&format!("{label}, occluded, {kernel:?}"));
    }
}

mod peer {
    //! Embree 3 through the `embree` crate, one ray at a time (rtcIntersect1 and rtcOccluded1).
    use embree::{CommittedScene, Device, Geometry, IntersectContext, RayHit, Scene, TriangleMesh};
    use raystream::ray::{Hit, Ray};
    use raystream::scene::Geometry as Triangles;

    /// Traces `rays` through an Embree scene of `g`'s triangles, one mesh so `primID` is the triangle index:
    /// closest hits and occlusion.
    pub fn trace(g: &Triangles, rays: &[Ray]) -> (Vec<Hit>, Vec<bool>) {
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
        let mut scene = Scene::new(&device);
        scene.attach_geometry(geometry);
        let committed = scene.commit();
        (rays.iter().map(|r| closest(&committed, r)).collect(), rays.iter().map(|r| occluded(&committed, r)).collect())
    }

    fn embree_ray(r: &Ray) -> embree::Ray {
        let o = cgmath::Vector3::new(r.origin.x, r.origin.y, r.origin.z);
        let d = cgmath::Vector3::new(r.direction.x, r.direction.y, r.direction.z);
        embree::Ray::segment(o, d, r.tnear, r.tfar)
    }

    fn closest(scene: &CommittedScene, r: &Ray) -> Hit {
        let mut rh = RayHit::new(embree_ray(r));
        scene.intersect(&mut IntersectContext::incoherent(), &mut rh);
        if rh.hit.hit() {
            Hit { t: rh.ray.tfar, prim: rh.hit.primID }
        } else {
            Hit::NONE
        }
    }

    fn occluded(scene: &CommittedScene, r: &Ray) -> bool {
        let mut ray = embree_ray(r);
        scene.occluded(&mut IntersectContext::incoherent(), &mut ray);
        // Embree 3 marks an occluded ray by setting tfar to -inf.
        ray.tfar == f32::NEG_INFINITY
    }
}

/// Camera rays through the pixel centres of a `w` x `h` view of the scene's camera, then from each hit a mirror
/// reflection, a random direction off the surface and a shadow segment to each light, as the Embree harness makes
/// them; and random segments inside the scene's bounds. Secondary origins are offset as the renderer offsets them.
fn ray_sets(scene: &raystream::scene::Scene, bvh: &Bvh, w: u32, h: u32) -> Vec<(&'static str, Vec<Ray>)> {
    let frame = raystream::generate::CameraFrame::new(&scene.camera, w, h);
    let eye = scene.camera.eye;
    let camera: Vec<Ray> = (0..h * w)
        .map(|k| {
            let d = frame.direction((k % w) as f32 + 0.5, (k / w) as f32 + 0.5);
            Ray { origin: eye, direction: d, tnear: 0.0, tfar: f32::INFINITY }
        })
        .collect();
    let hits = trace::trace_closest(bvh, &camera, Kernel::Single, 1, 0).expect("valid packet size");
    let mut rng = Pcg32::new(7);
    let (mut reflection, mut diffuse, mut shadow) = (Vec::new(), Vec::new(), Vec::new());
    for (ray, hit) in camera.iter().zip(&hits).filter(|(_, h)| h.is_hit()) {
        let [a, b, c] = scene.geometry.triangle(hit.prim as usize);
        let n = (b - a).cross(c - a).normalize();
        let n = if n.dot(ray.direction) > 0.0 { -n } else { n };
        let extent = a.abs().max(b.abs()).max(c.abs()).max_element();
        let p = raystream::spawn::offset_origin_scaled(ray.origin + hit.t * ray.direction, n, extent);
        let segment = |direction: Vec3, tfar: f32| Ray { origin: p, direction, tnear: 0.0, tfar };
        reflection.push(segment(raystream::shade::reflect(ray.direction, n), f32::INFINITY));
        let d = rng.direction();
        diffuse.push(segment(if d.dot(n) < 0.0 { -d } else { d }, f32::INFINITY));
        // The shipped scenes' lights are point lights; an area light has no one position to aim at.
        let points = scene.lights.iter().filter_map(|l| match l {
            raystream::scene::Light::Point(l) => Some(l.position),
            raystream::scene::Light::Area(_) => None,
        });
        shadow.extend(points.map(|q| segment(q - p, raystream::spawn::SHADOW_TFAR)));
    }
    let (lo, hi) = scene.geometry.bounds().expect("the scene has triangles");
    let random: Vec<Ray> = (0..100_000)
        .map(|_| {
            let a = lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            let b = lo + (hi - lo) * Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            Ray { origin: a, direction: b - a, tnear: 0.0, tfar: 1.0 }
        })
        .collect();
    vec![("camera", camera), ("reflection", reflection), ("diffuse", diffuse), ("shadow", shadow), ("random", random)]
}

#[test]
fn builtin_scenes_agree_with_embree() {
    let glass_and_metal = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/glass_and_metal.toml");
    let scenes = [
        ("default scene", raystream::scene::default_scene()),
        ("glass_and_metal", raystream::scene::load_scene(&glass_and_metal).expect("the shipped scene loads")),
    ];
    for (name, scene) in &scenes {
        let tris = scene.geometry.triangles();
        let bvh = Bvh::build(&tris);
        for (set, rays) in ray_sets(scene, &bvh, 320, 240) {
            let (closest, occluded) = peer::trace(&scene.geometry, &rays);
            compare_kernels(&format!("{name}, {set}"), &tris, &bvh, &rays, &closest, &occluded);
        }
    }
}

/// Embree's hits as `embree-rays` dumps them: f32 `t` then u32 triangle per ray.
fn read_hits(path: &Path) -> Vec<Hit> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    b.chunks_exact(8)
        .map(|c| Hit {
            t: f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            prim: u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
        })
        .collect()
}

#[test]
fn conference_dump_agrees_with_embree() {
    const HOW: &str = "make the dump with `../shared/anchors/embree-rays ../shared/scenes/conference/conference.obj \
                       1024 768 1500 450 500 0 100 -400 60 300 600 -200 DIR 1` (libembree-dev and g++; .ci/run \
                       does this) and set RAYSTREAM_EMBREE_RAYS=DIR, or set RAYSTREAM_EMBREE_RAYS=skip to opt out";
    let dir = match std::env::var_os("RAYSTREAM_EMBREE_RAYS") {
        Some(v) if v == "skip" => {
            eprintln!("conference dump comparison skipped: RAYSTREAM_EMBREE_RAYS=skip");
            return;
        }
        Some(v) => PathBuf::from(v),
        None => panic!("RAYSTREAM_EMBREE_RAYS is not set: {HOW}"),
    };
    let obj = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/conference/conference.obj");
    let mesh = raystream::scene::obj::load_obj(&obj).unwrap_or_else(|e| panic!("{e}: the dump needs ../shared"));
    let tris = mesh.geometry.triangles();
    let bvh = Bvh::build(&tris);
    for set in ["primary", "reflection", "diffuse"] {
        let rays = trace::read_rays(dir.join(format!("{set}.rays"))).unwrap_or_else(|e| panic!("{e}: {HOW}"));
        let want = read_hits(&dir.join(format!("{set}.embree.hits")));
        assert_eq!(rays.len(), want.len(), "{set}: rays and Embree's hits differ in number");
        for kernel in [Kernel::Single, Kernel::Packet, Kernel::Wide] {
            let got = trace::trace_closest(&bvh, &rays, kernel, trace::DEFAULT_PACKET, 0).expect("valid packet");
            Tally::closest(&tris, &rays, &got, &want).check(&format!("conference {set}, {kernel:?}"));
        }
    }
    let rays = trace::read_rays(dir.join("shadow.rays")).unwrap_or_else(|e| panic!("{e}: {HOW}"));
    let path = dir.join("shadow.embree.occluded");
    let want: Vec<bool> =
        std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).iter().map(|&b| b != 0).collect();
    for kernel in [Kernel::Single, Kernel::Packet, Kernel::Wide] {
        let got = trace::trace_occluded(&bvh, &rays, kernel, trace::DEFAULT_PACKET, 0).expect("valid packet");
        Tally::occluded(&tris, &rays, &got, &want).check(&format!("conference shadow, {kernel:?}"));
    }
}
