//! The render loop: generate, traverse, shade, spawn, with secondary rays waiting in per-depth queues.
//!
//! For every tile the loop generates the camera rays in batches of whole packets (a block of pixels at one sample,
//! or one pixel's samples: [`PacketLayout`]) and sends each through the stages; then, until every queue is empty,
//! it takes the deepest non-empty queue, lets the assembly policy cut it into packets, and sends that batch
//! through the same stages. Draining deepest first, with batches of at most `capacity / branching` rays, bounds
//! the rays in flight by `(max_depth + 1) * queues * capacity` plus the batch in hand (see [`crate::queue`]).
//!
//! Which stages a batch goes through is the scene's [`RenderPlan`]: one light-sample pass per light sample of each
//! light, one child pass per child slot, the queues the plan lists and no others.
//!
//! Tiles are rendered in parallel, each from start to finish by one worker. There is one worker per thread of the
//! pool, for the whole render: it takes the next tile of the list (a shared counter, so tiles go out in scanline
//! order and the threads stay balanced to the last tile) until none is left. Each worker owns one bumpalo arena,
//! reset for every tile, in which the tile's streams and queues live, and its own statistics, merged once at the
//! end; the only shared writes per tile are the film's (integer sums under a lock) and the progress counter.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;

use crate::bvh::{BoxTest, BuildQuality, Bvh, IntersectionTests, MotionBvh, TriangleTest, UpdatePolicy, UpdateReport};
use crate::error::{Error, Result};
use crate::film::{Image, Tile, TileFilm};
use crate::generate::{CameraBatches, CameraView, PacketLayout, PacketShape};
use crate::light::LightSource;
use crate::plan::RenderPlan;
use crate::policy::{assemble_checked, AssemblyPolicy};
use crate::queue::{QueueSet, RayQueue};
use crate::ray::Hit;
use crate::scene::{ImageSettings, Material, Scene, TreeSettings};
use crate::shade::{scatter, shade, shade_light, MaterialGroups, Shaded, ShadingScene};
use crate::spawn::{number_runs, spawn_children, spawn_shadows, SpawnLimits};
use crate::split::{Chunk, FilmSums, SampleRange};
use crate::stats::Stats;
use crate::stream::{HitStream, Packet, RayStream, RayType};
use crate::traverse::{self, Kernel};

/// How to render: the knobs that change speed but never the image.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Pixel block of a camera-ray packet (or, in the [`PacketLayout::Samples`] layout, the most samples of one
    /// pixel in a packet), and the largest packet any policy may form.
    pub packet: PacketShape,
    /// What a camera-ray packet holds: a block of pixels at one sample, or one pixel's samples.
    pub layout: PacketLayout,
    /// Worker threads; 0 uses every core.
    pub threads: usize,
    /// Side of the square tiles that workers take, in pixels.
    pub tile_size: u32,
    /// Rays each queue holds. Batches hold at most `queue_capacity / branching` rays (the plan's branching factor),
    /// which must be at least one packet.
    pub queue_capacity: usize,
    /// The ray/triangle test of every kernel (watertight by default). Unlike the other options this one can
    /// change the image, which is why it is here: to measure what accuracy costs.
    pub triangle_test: TriangleTest,
    /// The ray/box test (conservative by default); like `triangle_test`, here to measure what accuracy costs.
    pub box_test: BoxTest,
    /// The traversal kernel ([`Kernel::Auto`] by default: the fastest for the tests, the packet size and the
    /// policy, see [`RenderOptions::resolved_kernel`]). Never changes the image.
    pub kernel: Kernel,
    /// Collect the work counters (box and primitive tests, packet node visits, active lanes) and the per-stage
    /// timings into [`Stats`]. Off by default: the counted render is its own monomorphisation of the loop and the
    /// kernels, so leaving this off costs nothing.
    pub count_work: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            packet: PacketShape { width: 8, height: 8 },
            layout: PacketLayout::Pixels,
            threads: 0,
            tile_size: 32,
            queue_capacity: 1024,
            triangle_test: TriangleTest::Watertight,
            box_test: BoxTest::Conservative,
            kernel: Kernel::Auto,
            count_work: false,
        }
    }
}

impl RenderOptions {
    /// The default options with camera packets of `packet`, the queues sized for `plan`
    /// ([`RenderPlan::queue_capacity`]): room for the plan's branching at any packet size. The capacity never
    /// changes the image.
    pub fn for_plan(plan: &RenderPlan, packet: PacketShape) -> RenderOptions {
        let d = RenderOptions::default();
        RenderOptions { packet, queue_capacity: plan.queue_capacity(d.queue_capacity, packet.rays()), ..d }
    }

    fn validate<P: AssemblyPolicy + ?Sized>(&self, branching: u32, policy: &P) -> Result<()> {
        // A shape built field by field bypasses `PacketShape::new`; a zero side would make no packets at all.
        if PacketShape::new(self.packet.width, self.packet.height).is_none() {
            return Err(Error::Setting(format!(
                "packet {} must have sides of at least 1 and at most {} rays",
                self.packet,
                crate::ray::MAX_PACKET
            )));
        }
        let batch = QueueSet::batch_size(self.queue_capacity, branching);
        if self.tile_size == 0 || self.queue_capacity < branching as usize || batch < self.packet.rays() {
            return Err(Error::Setting(format!(
                "queue capacity {} must hold {branching} children of each ray of a {} packet (tile size {})",
                self.queue_capacity, self.packet, self.tile_size
            )));
        }
        self.kernel.resolve(self.workload(policy))?;
        Ok(())
    }

    /// What a render with these options and `policy` traces, for [`Kernel::resolve`]: these options' tests, and
    /// packets of up to [`RenderOptions::packet`] rays unless the policy traces secondary rays alone
    /// ([`AssemblyPolicy::packet_limit`]). The render's packets are taken as coherent: camera, shadow and
    /// reflection queues are (the hybrid's coherence test sends the others ray by ray).
    pub fn workload<P: AssemblyPolicy + ?Sized>(&self, policy: &P) -> traverse::Workload {
        let packet_rays = policy.packet_limit(self.packet.rays());
        traverse::Workload { tests: self.tests(), packet_rays, coherent: true }
    }

    /// [`RenderOptions::kernel`] resolved for a render with `policy` ([`RenderOptions::workload`]).
    ///
    /// # Errors
    /// [`Error::Setting`] for a kernel that is not available or cannot run the tests.
    pub fn resolved_kernel_checked<P: AssemblyPolicy + ?Sized>(&self, policy: &P) -> Result<Kernel> {
        self.kernel.resolve(self.workload(policy))
    }

    /// The kernel every traversal of a render with `policy` runs, never [`Kernel::Auto`]: what summaries,
    /// statistics and reports name. `validate` has refused the kernels that do not resolve; the reference kernel
    /// would give the same image anyway.
    pub fn resolved_kernel<P: AssemblyPolicy + ?Sized>(&self, policy: &P) -> Kernel {
        self.resolved_kernel_checked(policy).unwrap_or(Kernel::Single)
    }

    /// How every traversal of a render with `policy` runs: the resolved kernel and the tests.
    pub fn traversal<P: AssemblyPolicy + ?Sized>(&self, policy: &P) -> traverse::Traversal {
        traverse::Traversal { kernel: self.resolved_kernel(policy), tests: self.tests() }
    }

    /// The tests every traversal of the render runs.
    fn tests(&self) -> IntersectionTests {
        IntersectionTests { triangle: self.triangle_test, boxes: self.box_test }
    }
}

/// What bringing a renderer to a frame of an animation did ([`follow_frame`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameUpdate {
    /// The BVH refit or rebuild of a frame whose geometry moved ([`Renderer::update`]); `None` for the first frame
    /// (built) and for frames where only the camera moved (the BVH kept).
    pub report: Option<UpdateReport>,
    /// True for the first frame, whose renderer was built.
    pub built: bool,
    /// Wall-clock time of the whole update (BVH and shading tables, or only the view).
    pub time: Duration,
}

impl FrameUpdate {
    /// `build`, `kept`, `refit`, or `rebuild` with its reason: for summaries and statistics.
    pub fn label(&self) -> String {
        use crate::bvh::{RebuildReason, UpdateAction};
        match (self.built, &self.report) {
            (true, _) => "build".into(),
            (false, None) => "kept".into(),
            (false, Some(r)) => match r.action {
                UpdateAction::Refit => format!("refit (SAH ratio {:.3})", r.sah_ratio),
                UpdateAction::Rebuild(RebuildReason::Degraded) => format!("rebuild (SAH ratio {:.3})", r.sah_ratio),
                UpdateAction::Rebuild(RebuildReason::Revived { triangle }) => {
                    format!("rebuild (degenerate triangle {triangle} became valid)")
                }
            },
        }
    }
}

/// Brings `renderer` to `scene`, a frame of an animation: the first frame (`None`) builds it at `quality`; a frame
/// whose geometry moved refits its BVH, or rebuilds it past the renderer's [`UpdatePolicy`] ([`Renderer::update`]);
/// a frame where only the camera moved keeps the BVH and takes the new view ([`Renderer::set_view`]).
///
/// # Errors
/// Whatever [`Renderer::with_build_quality`], [`Renderer::update`] or [`Renderer::set_view`] refuse.
pub fn follow_frame(
    renderer: &mut Option<Renderer>,
    scene: &Scene,
    geometry_moved: bool,
    quality: BuildQuality,
) -> Result<FrameUpdate> {
    let start = Instant::now();
    let (report, built) = match renderer {
        None => {
            *renderer = Some(Renderer::with_build_quality(scene, quality)?);
            (None, true)
        }
        Some(r) if geometry_moved => (Some(r.update(scene)?), false),
        Some(r) => {
            r.set_view(scene)?;
            (None, false)
        }
    };
    Ok(FrameUpdate { report, built, time: start.elapsed() })
}

/// A finished render.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    /// The image, linear RGB.
    pub image: Image,
    /// What was traced, per depth and ray type.
    pub stats: Stats,
    /// Wall-clock time of the render itself (not of loading or building).
    pub elapsed: Duration,
    /// CPU time the worker threads spent on the render, summed over the threads (time a thread was preempted is not
    /// counted, so on a shared machine it measures the work where the wall clock measures the wait too); `None`
    /// where the system does not tell (see [`crate::cputime`]).
    pub cpu: Option<Duration>,
}

/// One batch that a render traced, kept by [`Renderer::record_traversals`] to be traced again without the rest of
/// the render ([`crate::replay`]): the rays as the traverse stage got them, the packets it got them in, and what
/// it answered.
#[derive(Clone, Debug)]
pub struct TracedBatch {
    /// The type of the batch's rays: shadow types ask for occlusion, the others for the closest hit.
    pub kind: RayType,
    /// The rays, in the order the kernel took them.
    pub rays: Vec<crate::stream::RayRecord>,
    /// The packets the policy (or the camera) cut them into.
    pub packets: Vec<Packet>,
    /// The traverse stage's answer for each ray, in the order of `rays`.
    pub answers: TracedAnswers,
}

/// What the traverse stage answered for the rays of a [`TracedBatch`].
#[derive(Clone, Debug, PartialEq)]
pub enum TracedAnswers {
    /// Closest hits (`t` and triangle; a miss is [`Hit::MISS`] at `+inf`), for every type but the shadow types.
    Closest(Vec<Hit>),
    /// Whether each shadow ray is occluded.
    Occluded(Vec<bool>),
}

impl TracedBatch {
    fn of(kind: RayType, rays: &RayStream<'_>, packets: &[Packet], answers: TracedAnswers) -> TracedBatch {
        let rays = (0..rays.len()).map(|i| rays.get(i)).collect();
        TracedBatch { kind, rays, packets: packets.to_vec(), answers }
    }
}

/// Where a recording render puts its batches; `None` in every other render (one check per batch).
type Recorder<'r> = Option<&'r Mutex<Vec<TracedBatch>>>;

/// The exact film of some chunks of a render, before the division by sample count: what a farm task returns.
#[derive(Clone, Debug)]
pub struct ChunksOutput {
    /// Fixed-point sums and sample counts on the chunks' bounding rectangle.
    pub sums: FilmSums,
    /// What was traced, per depth and ray type.
    pub stats: Stats,
    /// Wall-clock time of the render itself.
    pub elapsed: Duration,
    /// CPU time of the worker threads on the render, as [`RenderOutput::cpu`].
    pub cpu: Option<Duration>,
}

/// A scene prepared for rendering: its BVH built and its shading data laid out.
pub struct Renderer {
    /// The static triangles (moving ones are left out as degenerate, see [`static_triangles`]).
    bvh: Bvh,
    /// The triangles that move over the open shutter, when some do.
    motion: Option<MotionBvh>,
    shading: ShadingScene,
    plan: RenderPlan,
    /// The plan's queued types, looked up once rather than by name for every tile.
    queue_kinds: Vec<RayType>,
    camera: CameraView,
    image: ImageSettings,
    tree: TreeSettings,
    build_time: Duration,
    update_policy: UpdatePolicy,
}

/// Everything a [`Renderer`] holds but its BVH, prepared from a scene after checking it.
struct Prepared {
    shading: ShadingScene,
    plan: RenderPlan,
    camera: CameraView,
    image: ImageSettings,
    tree: TreeSettings,
}

impl Prepared {
    fn new(scene: &Scene) -> Result<Prepared> {
        scene.image.validate().map_err(Error::Setting)?;
        scene.tree.validate().map_err(Error::Setting)?;
        let ImageSettings { width, height, .. } = scene.image;
        let g = &scene.geometry;
        if g.material_of.len() != g.len() || g.material_of.iter().any(|&m| m as usize >= scene.materials.len()) {
            return Err(Error::Setting("a triangle names a material the scene does not have".into()));
        }
        for m in &scene.materials {
            match &m.material {
                Material::Dielectric(d) if !(0.0..=1.0).contains(&d.roughness) => {
                    let msg = format!("material `{}`: roughness {} is outside [0, 1]", m.name, d.roughness);
                    return Err(Error::Setting(msg));
                }
                Material::Glossy(g) if !(g.ns >= 0.0 && g.ns.is_finite()) => {
                    let msg = format!("material `{}`: ns {} is not a finite number of at least 0", m.name, g.ns);
                    return Err(Error::Setting(msg));
                }
                _ => {}
            }
        }
        if g.indices.iter().flatten().any(|&v| v as usize >= g.positions.len()) {
            return Err(Error::Setting("a triangle names a vertex the scene does not have".into()));
        }
        let plan = RenderPlan::new(scene);
        Ok(Prepared {
            shading: ShadingScene::new(scene)?,
            camera: CameraView::new(scene, width, height, plan.effects.motion_blur),
            plan,
            image: scene.image.clone(),
            tree: scene.tree.clone(),
        })
    }

    fn into_renderer(
        self,
        (bvh, motion): (Bvh, Option<MotionBvh>),
        build_time: Duration,
        update_policy: UpdatePolicy,
    ) -> Renderer {
        let Prepared { shading, plan, camera, image, tree } = self;
        let queue_kinds = plan.queue_types();
        Renderer { bvh, motion, shading, queue_kinds, plan, camera, image, tree, build_time, update_policy }
    }
}

/// The moving triangles of `scene` over its open shutter, in their BVH, or `None` when nothing moves then (a
/// closed shutter, or no moving geometry): the render is then exactly the render without motion.
fn motion_of(scene: &Scene) -> Option<MotionBvh> {
    let sg = scene.shutter_geometry.as_ref()?;
    let ids = sg.moving_triangles(&scene.geometry);
    if ids.is_empty() {
        return None;
    }
    let per_triangle: Vec<Vec<[glam::Vec3; 3]>> = ids.iter().map(|&t| sg.keyed_corners(&scene.geometry, t)).collect();
    let keys = (0..sg.positions.len()).map(|k| per_triangle.iter().map(|c| c[k]).collect()).collect();
    Some(MotionBvh::build(sg.times, ids, keys))
}

/// The triangles of the static BVH: `scene`'s, with those `motion` holds made degenerate (all corners at the
/// origin), which the build leaves out, so that triangle indices stay the scene's.
fn static_triangles(scene: &Scene, motion: Option<&MotionBvh>) -> Vec<[glam::Vec3; 3]> {
    let mut triangles = scene.geometry.triangles();
    for &t in motion.map_or(&[][..], |m| m.ids()) {
        triangles[t as usize] = [glam::Vec3::ZERO; 3];
    }
    triangles
}

impl Renderer {
    /// Builds the BVH (at the default [`BuildQuality`]) and shading tables for `scene`, after checking its
    /// settings.
    pub fn new(scene: &Scene) -> Result<Renderer> {
        Renderer::with_build_quality(scene, BuildQuality::default())
    }

    /// [`Renderer::new`] with the BVH built at `quality`.
    pub fn with_build_quality(scene: &Scene, quality: BuildQuality) -> Result<Renderer> {
        let prepared = Prepared::new(scene)?;
        let start = Instant::now();
        let motion = motion_of(scene);
        let bvh = Bvh::build_with(&static_triangles(scene, motion.as_ref()), quality);
        let build_time = start.elapsed();
        Ok(prepared.into_renderer((bvh, motion), build_time, UpdatePolicy::default()))
    }

    /// Moves to `scene`, a later frame of the scene this renderer was made from: the same triangles (count and
    /// order; their corners, the camera, materials, lights and settings may all differ). The BVH is refit, or
    /// rebuilt when its SAH cost has grown past the renderer's [`Renderer::update_policy`] ([`Bvh::update`]); the shading tables, lights, plan
    /// and camera are prepared again from `scene`. Nothing is reloaded. On error the renderer is unchanged.
    ///
    /// # Errors
    /// [`Error::Setting`] when `scene` has another number of triangles than the renderer's, a vertex position that
    /// is not finite (named by its index), or anything [`Renderer::new`] refuses.
    ///
    /// # Example
    /// ```
    /// use raystream::policy::Policy;
    /// use raystream::render::{RenderOptions, Renderer};
    ///
    /// let mut scene = raystream::scene::default_scene();
    /// scene.image.width = 32;
    /// scene.image.height = 24;
    /// let mut renderer = Renderer::new(&scene)?;
    /// for frame in 1..4 {
    ///     // Lift the whole scene a little each frame (a real animation would move some vertices).
    ///     let lifted: Vec<_> = scene.geometry.positions.iter().map(|p| *p + glam::Vec3::Y * 0.01).collect();
    ///     scene.set_positions(&lifted)?;
    ///     let report = renderer.update(&scene)?;
    ///     println!("frame {frame}: {:?} in {:?}", report.action, report.refit_time + report.rebuild_time);
    ///     renderer.render(&Policy::RayType, &RenderOptions::default())?;
    /// }
    /// # Ok::<(), raystream::Error>(())
    /// ```
    pub fn update(&mut self, scene: &Scene) -> Result<UpdateReport> {
        let (had, has) = (self.shading.corners.len(), scene.geometry.len());
        if had != has {
            return Err(Error::Setting(format!(
                "the scene has {has} triangles and the renderer {had}: an update moves the same triangles; make a new \
                 Renderer for other geometry"
            )));
        }
        if let Some((i, p)) = scene.geometry.positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(Error::Setting(format!("vertex {i}: position {p} is not finite")));
        }
        let prepared = Prepared::new(scene)?;
        let motion = motion_of(scene);
        let report = self.bvh.update(&static_triangles(scene, motion.as_ref()), self.update_policy)?;
        self.motion = motion;
        let Prepared { shading, plan, camera, image, tree } = prepared;
        (self.shading, self.queue_kinds, self.plan, self.camera) = (shading, plan.queue_types(), plan, camera);
        (self.image, self.tree) = (image, tree);
        if report.rebuilt() {
            self.build_time = report.rebuild_time;
        }
        Ok(report)
    }

    /// When [`Renderer::update`] rebuilds the BVH rather than refit it; the default is [`UpdatePolicy::default`].
    pub fn update_policy(&self) -> UpdatePolicy {
        self.update_policy
    }

    /// Sets when [`Renderer::update`] rebuilds the BVH.
    pub fn set_update_policy(&mut self, policy: UpdatePolicy) {
        self.update_policy = policy;
    }

    /// The scene's BVH: of its static triangles when some move over the open shutter ([`Renderer::motion`]).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// The triangles that move over the open shutter, in their BVH over time-swept boxes; `None` when nothing
    /// moves while the shutter is open.
    pub fn motion(&self) -> Option<&MotionBvh> {
        self.motion.as_ref()
    }

    /// Runs the wide kernel on the SIMD path `isa` (by default `RAYSTREAM_ISA` when valid, else the widest the CPU
    /// has). The image does not depend on it.
    ///
    /// # Errors
    /// [`Error::Setting`] if this CPU cannot run `isa`.
    pub fn set_isa(&mut self, isa: crate::simd::Isa) -> Result<()> {
        self.bvh.set_isa(isa)
    }

    /// Takes `scene`'s camera, frame, shutter and image settings, and the plan they make, keeping the BVH and the
    /// shading tables: for a frame of an animation in which only the camera moved. `scene` must have the geometry,
    /// materials and lights the renderer was built from.
    ///
    /// # Errors
    /// [`Error::Setting`] when the image settings are out of range.
    pub fn set_view(&mut self, scene: &Scene) -> Result<()> {
        scene.image.validate().map_err(Error::Setting)?;
        let plan = RenderPlan::new(scene);
        self.camera = CameraView::new(scene, scene.image.width, scene.image.height, plan.effects.motion_blur);
        self.queue_kinds = plan.queue_types();
        self.plan = plan;
        self.image = scene.image.clone();
        Ok(())
    }

    /// What the render does: the effects the scene calls for, the sample dimensions, branching and queues.
    pub fn plan(&self) -> &RenderPlan {
        &self.plan
    }

    /// The most rays a tile can have in flight with `options` (the stated bound, which
    /// [`Stats::peak_rays_in_flight`] never exceeds): `(max_depth + 1) * queues * queue_capacity` waiting, where
    /// `queues` counts the plan's queued ray types, plus one batch in hand (at most `queue_capacity` rays).
    pub fn in_flight_bound(&self, options: &RenderOptions) -> usize {
        QueueSet::bound(self.tree.max_depth, self.plan.queues.len(), options.queue_capacity)
    }

    /// The whole render as one chunk: every pixel, every sample.
    pub fn whole(&self) -> Chunk {
        Chunk::full(self.image.width, self.image.height, self.image.spp)
    }

    /// How long building the BVH took.
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// Renders with `policy` grouping the secondary rays.
    ///
    /// # Errors
    /// [`Error::Setting`] when `options` are inconsistent, the worker threads cannot start, or `policy` breaks the
    /// [`AssemblyPolicy`] contract (a ray in no packet or in two, a packet too large or out of the batch): the
    /// render stops rather than return an image missing or doubling those rays.
    pub fn render<P: AssemblyPolicy>(&self, policy: &P, options: &RenderOptions) -> Result<RenderOutput> {
        self.render_with_progress(policy, options, &|_, _| {})
    }

    /// Renders like [`Renderer::render`], calling `progress(tiles_done, tiles_total)` after every tile.
    pub fn render_with_progress<P: AssemblyPolicy>(
        &self,
        policy: &P,
        options: &RenderOptions,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<RenderOutput> {
        // The whole render is one chunk, so a split render and its merge go through this very code.
        let out = self.render_chunks_with_progress(policy, options, &[self.whole()], progress)?;
        Ok(RenderOutput { image: out.sums.resolve(), stats: out.stats, elapsed: out.elapsed, cpu: out.cpu })
    }

    /// Renders `chunks` (pixel rectangles times sample ranges, out of the scene's spp) and returns their exact
    /// fixed-point sums with per-pixel sample counts, undivided, to merge with other parts of the same render
    /// (see [`crate::split`]). Every sample comes out exactly as in a whole render. The chunks may not overlap;
    /// together they may cover any part of the image, the BVH built once for all of them.
    pub fn render_chunks<P: AssemblyPolicy>(
        &self,
        policy: &P,
        options: &RenderOptions,
        chunks: &[Chunk],
    ) -> Result<ChunksOutput> {
        self.render_chunks_with_progress(policy, options, chunks, &|_, _| {})
    }

    /// Renders like [`Renderer::render_chunks`], calling `progress(tiles_done, tiles_total)` after every tile.
    pub fn render_chunks_with_progress<P: AssemblyPolicy>(
        &self,
        policy: &P,
        options: &RenderOptions,
        chunks: &[Chunk],
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<ChunksOutput> {
        let ImageSettings { width, height, spp, .. } = self.image;
        let whole = Chunk::full(width, height, spp);
        if let Some(c) = chunks.iter().find(|c| !c.within(&whole)) {
            return Err(Error::Setting(format!("{c} reaches outside the {width}x{height} image at {spp} spp")));
        }
        for (i, a) in chunks.iter().enumerate() {
            if let Some(both) = chunks[i + 1..].iter().find_map(|b| a.intersect(b)) {
                return Err(Error::Setting(format!("the chunks overlap: {both} are in two of them")));
            }
        }
        if options.count_work {
            self.render_impl::<P, true>(policy, options, chunks, progress, None)
        } else {
            self.render_impl::<P, false>(policy, options, chunks, progress, None)
        }
    }

    /// Renders the whole image like [`Renderer::render`] and keeps a copy of every batch the traverse stage
    /// traced, rays and packets, in the order they were traced on each thread: the input of the trace-only side
    /// of [`crate::replay`]. The copies cost a heap allocation per batch, so this render is not one to time.
    ///
    /// # Errors
    /// As [`Renderer::render`].
    pub fn record_traversals<P: AssemblyPolicy>(
        &self,
        policy: &P,
        options: &RenderOptions,
    ) -> Result<(RenderOutput, Vec<TracedBatch>)> {
        let record = Mutex::new(Vec::new());
        let out = self.render_impl::<P, false>(policy, options, &[self.whole()], &|_, _| {}, Some(&record))?;
        let output = RenderOutput { image: out.sums.resolve(), stats: out.stats, elapsed: out.elapsed, cpu: out.cpu };
        Ok((output, record.into_inner().expect("no tile panicked holding the record")))
    }

    fn render_impl<P: AssemblyPolicy, const COUNT: bool>(
        &self,
        policy: &P,
        options: &RenderOptions,
        chunks: &[Chunk],
        progress: &(dyn Fn(usize, usize) + Sync),
        record: Recorder<'_>,
    ) -> Result<ChunksOutput> {
        options.validate(self.plan.branching, policy)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(options.threads)
            .build()
            .map_err(|e| Error::Setting(format!("cannot start {} worker threads: {e}", options.threads)))?;
        let work: Vec<(Tile, SampleRange)> = chunks
            .iter()
            .flat_map(|c| c.region.tiles(options.tile_size).into_iter().map(move |tile| (tile, c.samples)))
            .collect();
        let window = chunks.iter().map(|c| c.region).reduce(|a, b| a.bounds(&b));
        let window = window.ok_or_else(|| Error::Setting("no chunk to render".into()))?;
        // Tiles add into one film as they finish: integer sums, so the order they finish in changes nothing.
        let film = Mutex::new(FilmSums::new(self.image.width, self.image.height, window));
        let shared = SharedCounters::default();
        // The kernel is resolved once per render: every batch of every tile traverses the same way.
        let how = options.traversal(policy);
        if how.kernel.uses_wide_tree() {
            // The BVH8 is collapsed on first use: here, outside the timed render.
            self.bvh.wide();
        }
        // The pool's threads are running before the clocks start (thread creation is not timed), and their CPU
        // time is read on each of them, before and after.
        let cpu_start = crate::cputime::pool_threads(&pool);
        let start = Instant::now();
        let workers = pool.broadcast(|_| {
            // One arena and one statistics table per worker for the whole render: no arena is made, grown and
            // freed per piece of work, and no lock is taken per tile for the statistics.
            let mut arena = Bump::new();
            let mut stats = Stats { work_counted: COUNT, ..Stats::default() };
            while let Some(&(tile, samples)) = shared.next_tile(&work) {
                arena.reset();
                let rendered = self.render_tile::<P, COUNT>(policy, options, how, (tile, samples), &arena, record);
                let (sums, tile_stats) = rendered.inspect_err(|_| shared.stop())?;
                film.lock().expect("no tile panics holding the film").add_tile(tile, sums.sums(), samples.len());
                stats.merge(&tile_stats);
                progress(shared.done.fetch_add(1, Ordering::Relaxed) + 1, work.len());
            }
            Ok::<Stats, Error>(stats)
        });
        let elapsed = start.elapsed();
        let cpu = crate::cputime::since(cpu_start, crate::cputime::pool_threads(&pool));
        let mut stats = Stats { work_counted: COUNT, ..Stats::default() };
        for worker in workers {
            stats.merge(&worker?);
        }
        let sums = film.into_inner().expect("no tile panicked holding the film");
        Ok(ChunksOutput { sums, stats, elapsed, cpu })
    }

    fn render_tile<'a, P: AssemblyPolicy, const COUNT: bool>(
        &self,
        policy: &P,
        options: &RenderOptions,
        how: traverse::Traversal,
        (tile, samples): (Tile, SampleRange),
        arena: &'a Bump,
        record: Recorder<'a>,
    ) -> Result<(TileFilm<'a>, Stats)> {
        let mut work = TileWork::new_in(self, options, tile, arena, how, record);
        let batch = QueueSet::batch_size(options.queue_capacity, self.plan.branching);
        // Sample indices are the whole render's, and every sample value is keyed by them, the pixel and the path
        // key, so samples `a..b` here are exactly samples `a..b` of a whole render.
        let spp = self.image.spp;
        let mut camera =
            CameraBatches::new(tile, samples.start..samples.end, spp, options.layout, options.packet, batch)
                .with_sampler(self.shading.sampler);
        while camera.next_batch(&self.camera, &mut work.batch, &mut work.packets) {
            self.process_batch::<P, COUNT>(policy, options, 0, RayType::Primary, &mut work)?;
            while let Some((depth, kind)) = work.queues.deepest() {
                if kind.is_shadow() {
                    let queue = work.queues.queue(depth, kind);
                    trace_shadows::<P, COUNT>(
                        self,
                        policy,
                        options,
                        depth,
                        kind,
                        queue,
                        &mut work.out,
                        &mut work.shadows,
                    )?;
                } else {
                    work.queues.queue(depth, kind).pop_batch_into(batch, &mut work.batch);
                    let (max, seen) = (options.packet.rays(), &mut work.seen);
                    assemble_checked(policy, &mut work.batch, max, &mut work.packets, seen)
                        .map_err(|e| batch_error(e, depth, kind))?;
                    self.process_batch::<P, COUNT>(policy, options, depth, kind, &mut work)?;
                }
            }
        }
        work.out.stats.peak_rays_in_flight = work.queues.peak_in_flight() as u64;
        work.out.stats.rejected_contributions = work.out.film.rejected;
        Ok((work.out.film, work.out.stats))
    }

    /// Traverse, shade and spawn one batch, whose packets are already in `work.packets`.
    fn process_batch<P: AssemblyPolicy, const COUNT: bool>(
        &self,
        policy: &P,
        options: &RenderOptions,
        depth: u32,
        kind: RayType,
        work: &mut TileWork<'_>,
    ) -> Result<()> {
        work.queues.note_in_flight(work.batch.len());
        let out = &mut work.out;
        let clock = Clock::<COUNT>::start();
        let stats = out.stats.bounce_mut(depth, kind);
        let (how, motion) = (out.how, self.motion.as_ref());
        traverse::closest_all::<COUNT>(&self.bvh, motion, how, &work.batch, &work.packets, &mut work.hits, stats);
        let traverse_ns = clock.lap();
        if let Some(record) = out.record {
            let answers = TracedAnswers::Closest(
                work.hits.t.iter().zip(&work.hits.prim).map(|(&t, &prim)| Hit { t, prim }).collect(),
            );
            let batch = TracedBatch::of(kind, &work.batch, &work.packets, answers);
            record.lock().expect("no tile panics holding the record").push(batch);
        }
        shade(&self.shading, &work.batch, &work.hits, &mut out.film, &mut work.groups, &mut work.shaded);
        number_runs(&work.packets, &work.shaded, &mut work.next_run, &mut work.runs);
        // Shading time leaves out spawning shadow rays, which may trace a full shadow queue (timed as shadow work).
        let mut shade_ns = clock.lap() - traverse_ns;
        let scene = &self.shading;
        let lights = scene.lights.len();
        // Light samples: one pass per sample of each light, each leaving one shadow ray per lit hit.
        for l in 0..lights {
            let shadow = match scene.lights.sources[l] {
                LightSource::Point(_) => RayType::Shadow,
                LightSource::Area(_) => RayType::AreaShadow,
            };
            if !work.queues.has(shadow) {
                continue;
            }
            let samples = scene.samples_of(l);
            for j in 0..samples {
                let start = clock.lap();
                shade_light(scene, l, j, depth, &work.batch, &work.groups, &mut work.shaded);
                shade_ns += clock.lap() - start;
                let shadows = &mut work.shadows;
                let slot = (l, j, lights, samples);
                spawn_shadows(&work.batch, &work.runs, &work.shaded, depth, slot, shadow, &mut work.queues, |queue| {
                    trace_shadows::<P, COUNT>(self, policy, options, depth, shadow, queue, out, shadows)
                })?;
            }
        }
        // Child slots: one pass per slot the plan has (one, unless glossy materials branch).
        if depth < self.tree.max_depth {
            let start = clock.lap();
            let limits = SpawnLimits { tree: &self.tree };
            for k in 0..self.plan.branching {
                scatter(scene, k, &work.batch, &work.groups, &mut work.shaded);
                spawn_children(&work.batch, &work.runs, &work.shaded, depth, k, &limits, &mut work.queues);
            }
            shade_ns += clock.lap() - start;
        }
        if COUNT {
            let b = out.stats.bounce_mut(depth, kind);
            b.traverse_ns += traverse_ns;
            b.shade_ns += shade_ns;
        }
        Ok(())
    }
}

/// The counters the workers of a render share: the next tile to take and the tiles done, each on its own cache
/// line so that taking a tile does not invalidate the line another worker reads for its progress, and a stop flag
/// set by the first worker that fails.
#[derive(Default)]
struct SharedCounters {
    next: CacheLine<AtomicUsize>,
    done: CacheLine<AtomicUsize>,
    stopped: CacheLine<std::sync::atomic::AtomicBool>,
}

impl SharedCounters {
    /// The next tile of `work` for a worker to take, or `None` when all are taken or a worker has failed.
    fn next_tile<'w, T>(&self, work: &'w [T]) -> Option<&'w T> {
        if self.stopped.load(Ordering::Relaxed) {
            return None;
        }
        work.get(self.next.fetch_add(1, Ordering::Relaxed))
    }

    /// Stops the other workers after their current tile.
    fn stop(&self) {
        self.stopped.store(true, Ordering::Relaxed);
    }
}

/// A value alone on a 128-byte line pair (adjacent-line prefetch pulls two 64-byte lines together on x86).
#[derive(Default)]
#[repr(align(128))]
struct CacheLine<T>(T);

impl<T> std::ops::Deref for CacheLine<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

/// What a tile's render produces: its film and every statistic of its rays.
struct TileOutput<'a> {
    film: TileFilm<'a>,
    stats: Stats,
    /// How every traversal of the render runs: resolved once per render.
    how: traverse::Traversal,
    /// Where the batches go in a recording render ([`Renderer::record_traversals`]).
    record: Recorder<'a>,
}

/// Scratch of the shadow stage: the packets of a shadow queue, their answers, the policy check's marks.
struct ShadowScratch<'a> {
    packets: BVec<'a, Packet>,
    occluded: BVec<'a, bool>,
    seen: BVec<'a, bool>,
}

/// Traces every ray in a shadow queue of type `kind`, adds the unoccluded ones' contributions, and empties the
/// queue.
#[allow(clippy::too_many_arguments)] // the loop's state, passed apart so the caller can hold its queue borrowed
fn trace_shadows<P: AssemblyPolicy, const COUNT: bool>(
    renderer: &Renderer,
    policy: &P,
    options: &RenderOptions,
    depth: u32,
    kind: RayType,
    queue: &mut RayQueue<'_>,
    out: &mut TileOutput<'_>,
    scratch: &mut ShadowScratch<'_>,
) -> Result<()> {
    assemble_checked(policy, &mut queue.rays, options.packet.rays(), &mut scratch.packets, &mut scratch.seen)
        .map_err(|e| batch_error(e, depth, kind))?;
    let clock = Clock::<COUNT>::start();
    let stats = out.stats.bounce_mut(depth, kind);
    let (bvh, motion, how) = (&renderer.bvh, renderer.motion.as_ref(), out.how);
    let (packets, occluded) = (&scratch.packets, &mut scratch.occluded);
    traverse::occluded_all::<COUNT>(bvh, motion, how, &queue.rays, packets, occluded, stats);
    let traverse_ns = clock.lap();
    if let Some(record) = out.record {
        let batch = TracedBatch::of(kind, &queue.rays, packets, TracedAnswers::Occluded(occluded.to_vec()));
        record.lock().expect("no tile panics holding the record").push(batch);
    }
    let rays = &queue.rays;
    let n = rays.len();
    let (occluded, pixel, weight) = (&scratch.occluded[..n], &rays.pixel()[..n], &rays.weight()[..n]);
    for i in (0..n).filter(|&i| !occluded[i]) {
        // An unoccluded shadow ray's weight is the light's whole contribution (what `add_ray` with a radiance
        // of one adds, without the product).
        out.film.add(pixel[i], weight[i]);
    }
    if COUNT {
        let b = out.stats.bounce_mut(depth, kind);
        b.traverse_ns += traverse_ns;
        b.shade_ns += clock.lap() - traverse_ns;
    }
    queue.rays.clear();
    Ok(())
}

/// A policy's breach of contract, with the batch it happened on.
fn batch_error(e: Error, depth: u32, kind: RayType) -> Error {
    Error::Setting(format!("{e} (a batch of {} rays at depth {depth})", kind.name()))
}

/// A stage clock read once per batch, never per ray; with `COUNT` false it reads nothing and is compiled out.
struct Clock<const COUNT: bool>(Option<Instant>);

impl<const COUNT: bool> Clock<COUNT> {
    #[inline(always)]
    fn start() -> Self {
        Clock(if COUNT { Some(Instant::now()) } else { None })
    }

    /// Nanoseconds since `start`.
    #[inline(always)]
    fn lap(&self) -> u64 {
        self.0.map_or(0, |t| t.elapsed().as_nanos() as u64)
    }
}

/// One tile's streams and queues, all in the tile's arena (see the module docs for where arenas come from).
struct TileWork<'a> {
    queues: QueueSet<'a>,
    batch: RayStream<'a>,
    packets: BVec<'a, Packet>,
    hits: HitStream<'a>,
    shaded: Shaded<'a>,
    groups: MaterialGroups<'a>,
    runs: BVec<'a, u32>,
    next_run: u32,
    /// The policy check's marks for reflection and refraction batches.
    seen: BVec<'a, bool>,
    out: TileOutput<'a>,
    shadows: ShadowScratch<'a>,
}

impl<'a> TileWork<'a> {
    fn new_in(
        renderer: &Renderer,
        options: &RenderOptions,
        tile: Tile,
        arena: &'a Bump,
        how: traverse::Traversal,
        record: Recorder<'a>,
    ) -> Self {
        let capacity = options.queue_capacity;
        let batch = QueueSet::batch_size(capacity, renderer.plan.branching);
        TileWork {
            queues: QueueSet::new_in(renderer.tree.max_depth, capacity, &renderer.queue_kinds, arena),
            // Room for a whole queue, not one batch, so that taking a queue's rays trades storage with it
            // instead of copying them ([`RayQueue::pop_batch_into`]).
            batch: RayStream::with_capacity_in(capacity.max(batch), arena),
            packets: BVec::with_capacity_in(batch, arena),
            hits: HitStream::with_capacity_in(batch, arena),
            shaded: Shaded::with_capacity_in(batch, arena),
            groups: MaterialGroups::with_capacity_in(capacity, renderer.shading.materials.len(), arena),
            runs: BVec::with_capacity_in(capacity, arena),
            next_run: 0,
            seen: BVec::with_capacity_in(capacity, arena),
            out: TileOutput {
                film: TileFilm::new_in(tile, renderer.image.width, arena),
                stats: Stats::default(),
                how,
                record,
            },
            shadows: ShadowScratch {
                packets: BVec::with_capacity_in(capacity, arena),
                occluded: BVec::with_capacity_in(capacity, arena),
                seen: BVec::with_capacity_in(capacity, arena),
            },
        }
    }
}
