//! What the timing examples (`wide_rays`, `wide_packets`) share: the thread CPU clock, the CPU's name, and the
//! peers they time on the same rays (Embree 3 with `--features embree`, obvhs with `--features obvhs`).

/// This thread's CPU time in seconds (from `/proc/thread-self/schedstat`, which counts only time on a CPU, so
/// time the thread spends preempted by other processes is not counted); 0 where that file does not exist.
pub fn cpu_time() -> f64 {
    // Without a scheduler event first the file moves in whole ticks (4 ms here): see `raystream::cputime::thread`.
    std::thread::yield_now();
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|t| t.parse::<f64>().ok()))
        .map_or(0.0, |ns| ns * 1e-9)
}

/// The CPU's model name from `/proc/cpuinfo`, or "unknown".
pub fn cpu() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Embree 3 (Debian's libembree3 through the `embree` crate) on the same triangles, built with high quality as the
/// anchor harness does (`EMBREE_MEDIUM` set: medium), traced one ray at a time (`rtcIntersect1`, `rtcOccluded1`)
/// or as a stream (`rtcIntersect1M`, `rtcOccluded1M`, incoherent).
#[cfg(feature = "embree")]
pub mod peer {
    use embree::{CommittedScene, Device, Geometry, IntersectContext, RayHit, Scene, TriangleMesh};
    use glam::Vec3;
    use raystream::ray::{Hit, Ray};
    use std::cell::RefCell;

    pub struct Embree {
        scene: CommittedScene<'static>,
        /// The stream modes' rays, laid out before the clock starts (see [`Embree::stage`]).
        staged_hits: RefCell<Vec<RayHit>>,
        staged_rays: RefCell<Vec<embree::Ray>>,
    }

    /// The device and scene live as long as the program (leaked): the committed scene borrows both.
    fn leak<T>(x: T) -> &'static T {
        Box::leak(Box::new(x))
    }

    fn ray(r: &Ray) -> embree::Ray {
        let o = cgmath::Vector3::new(r.origin.x, r.origin.y, r.origin.z);
        let d = cgmath::Vector3::new(r.direction.x, r.direction.y, r.direction.z);
        embree::Ray::segment(o, d, r.tnear, r.tfar)
    }

    impl Embree {
        /// One mesh of `tris` (so Embree's primID is raystream's triangle index), committed; prints the build time.
        pub fn new(tris: &[[Vec3; 3]]) -> Embree {
            let device: &'static Device = leak(Device::new());
            let mut mesh = TriangleMesh::unanimated(device, tris.len(), 3 * tris.len());
            {
                let mut v = mesh.vertex_buffer.map();
                for (i, t) in tris.iter().enumerate() {
                    for k in 0..3 {
                        v[3 * i + k] = cgmath::Vector4::new(t[k].x, t[k].y, t[k].z, 0.0);
                    }
                }
                let mut ix = mesh.index_buffer.map();
                for i in 0..tris.len() {
                    let b = 3 * i as u32;
                    ix[i] = cgmath::Vector3::new(b, b + 1, b + 2);
                }
            }
            let mut geometry = Geometry::Triangle(mesh);
            geometry.commit();
            let mut scene = Scene::new(device);
            let quality = if std::env::var_os("EMBREE_MEDIUM").is_some() {
                embree::BuildQuality::MEDIUM
            } else {
                embree::BuildQuality::HIGH
            };
            // SAFETY: FFI into Embree with the live handle of a scene this function owns, before its commit; the
            // crate has no safe setter for the build quality, and the anchor harness builds with high quality.
            unsafe { embree::sys::rtcSetSceneBuildQuality(scene.handle(), quality) };
            scene.attach_geometry(geometry);
            let t0 = std::time::Instant::now();
            let scene = leak(scene).commit();
            println!("embree3: {quality:?} quality build {:.3} s", t0.elapsed().as_secs_f64());
            Embree { scene, staged_hits: RefCell::new(Vec::new()), staged_rays: RefCell::new(Vec::new()) }
        }

        /// Lays `rays` out in Embree's stream layout (`RTCRayHit` or `RTCRay` records), to be called before the
        /// clock starts: raystream's packet kernels get their SoA columns made outside the timed region too, and a
        /// renderer built on Embree's stream API would write its rays in this layout in the first place. Without
        /// it, [`Embree::run`] in stream mode lays them out itself, inside whatever it is timed by.
        pub fn stage(&self, rays: &[Ray], shadow: bool) {
            if shadow {
                let mut v = self.staged_rays.borrow_mut();
                v.clear();
                v.extend(rays.iter().map(ray));
            } else {
                let mut v = self.staged_hits.borrow_mut();
                v.clear();
                v.extend(rays.iter().map(|r| RayHit::new(ray(r))));
            }
        }

        /// Closest hits of `rays` into `hits`, or (`shadow`) their occlusion into `occ`, one ray at a time or as
        /// one stream.
        pub fn run(&self, rays: &[Ray], shadow: bool, stream: bool, hits: &mut [Hit], occ: &mut [bool]) {
            let mut ctx = IntersectContext::incoherent();
            match (shadow, stream) {
                (false, false) => {
                    for (h, r) in hits.iter_mut().zip(rays) {
                        let mut rh = RayHit::new(ray(r));
                        self.scene.intersect(&mut ctx, &mut rh);
                        *h = if rh.hit.hit() { Hit { t: rh.ray.tfar, prim: rh.hit.primID } } else { Hit::NONE };
                    }
                }
                (true, false) => {
                    for (o, r) in occ.iter_mut().zip(rays) {
                        let mut er = ray(r);
                        self.scene.occluded(&mut ctx, &mut er);
                        *o = er.tfar < 0.0;
                    }
                }
                (false, true) => {
                    if self.staged_hits.borrow().len() != rays.len() {
                        self.stage(rays, false);
                    }
                    let mut rh = self.staged_hits.borrow_mut();
                    self.scene.intersect_stream_aos(&mut ctx, &mut rh);
                    for (h, x) in hits.iter_mut().zip(rh.iter()) {
                        *h = if x.hit.hit() { Hit { t: x.ray.tfar, prim: x.hit.primID } } else { Hit::NONE };
                    }
                    // Spent (Embree wrote its answers into them): the next run without a `stage` lays them out again.
                    rh.clear();
                }
                (true, true) => {
                    if self.staged_rays.borrow().len() != rays.len() {
                        self.stage(rays, true);
                    }
                    let mut er = self.staged_rays.borrow_mut();
                    self.scene.occluded_stream_aos(&mut ctx, &mut er);
                    for (o, x) in occ.iter_mut().zip(er.iter()) {
                        *o = x.tfar < 0.0;
                    }
                    er.clear();
                }
            }
        }
    }
}

/// obvhs 0.4's compressed wide BVH8 (its medium build preset, as `examples/peers.rs` builds it) over the same
/// triangles, traced one ray at a time with its own CPU traversal and triangle test: `ray_traverse` for closest
/// hits, `ray_traverse_miss` (which stops at the first hit) for shadow rays.
#[cfg(feature = "obvhs")]
#[allow(dead_code)] // Every timing example includes this module; only wide_packets times obvhs.
pub mod obvhs_peer {
    use glam::Vec3;
    use obvhs::{cwbvh::builder::build_cwbvh_from_tris, cwbvh::CwBvh, ray::RayHit, triangle::Triangle};
    use raystream::ray::{Hit, Ray};

    pub struct Obvhs {
        bvh: CwBvh,
        tris: Vec<Triangle>,
    }

    impl Obvhs {
        /// Builds the tree; prints the build time.
        pub fn new(tris: &[[Vec3; 3]]) -> Obvhs {
            let tris: Vec<Triangle> =
                tris.iter().map(|t| Triangle { v0: t[0].into(), v1: t[1].into(), v2: t[2].into() }).collect();
            let t0 = std::time::Instant::now();
            let bvh = build_cwbvh_from_tris(&tris, obvhs::BvhBuildParams::medium_build(), &mut Default::default());
            println!("obvhs: medium build {:.3} s", t0.elapsed().as_secs_f64());
            Obvhs { bvh, tris }
        }

        /// Closest hits of `rays` into `hits`, or (`shadow`) their occlusion into `occ`.
        pub fn run(&self, rays: &[Ray], shadow: bool, hits: &mut [Hit], occ: &mut [bool]) {
            let (bvh, tris) = (&self.bvh, &self.tris);
            let ray = |r: &Ray| obvhs::ray::Ray::new(r.origin.into(), r.direction.into(), r.tnear, r.tfar);
            if shadow {
                for (o, r) in occ.iter_mut().zip(rays) {
                    *o = !bvh
                        .ray_traverse_miss(ray(r), |ray, id| tris[bvh.primitive_indices[id] as usize].intersect(ray));
                }
            } else {
                for (h, r) in hits.iter_mut().zip(rays) {
                    let mut hit = RayHit::none();
                    *h = if bvh.ray_traverse(ray(r), &mut hit, |ray, id| {
                        tris[bvh.primitive_indices[id] as usize].intersect(ray)
                    }) {
                        Hit { t: hit.t, prim: bvh.primitive_indices[hit.primitive_id as usize] }
                    } else {
                        Hit::NONE
                    };
                }
            }
        }
    }
}
