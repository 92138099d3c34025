//! The assembly-policy benchmark behind `raystream bench`, as measurement: [`run`] sweeps policies, packet sizes,
//! scenes and rendering modes, times each configuration a few times (medians), counts the work once per
//! configuration, and returns the [`Measurement`]s. Writing them up (Markdown tables in the shape of Boulos et al.
//! 2007's, SVG figures, the machine's description) is the `raystream` binary's business, not the library's.
//!
//! Policies are compared as ratios within one run, on one machine, with the same rays: the image (and so the ray
//! set) is identical whatever the policy or packet size.

use serde::Serialize;

use glam::Vec3;

use crate::bvh::BuildQuality;
use crate::error::{Error, Result};
use crate::generate::{PacketLayout, PacketShape};
use crate::policy::{AssemblyPolicy, Policy};
use crate::render::{RenderOptions, RenderOutput, Renderer};
use crate::rng::SamplerKind;
use crate::scene::{Dielectric, Geometry, Light, Material, Phong, PointLight, Scene};
use crate::simd::Isa;
use crate::stats::{median, BvhSummary, Stats};
use crate::traverse::Kernel;

/// Rendering mode of the paper's Table 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Mode {
    /// Ray casting with shadows: camera rays and their shadow rays only (`max_depth` 0).
    Rcs,
    /// Whitted ray tracing to the scene's own `max_depth`.
    Wrt,
    /// Distribution ray tracing: the scene's own effects (lens, area lights, glossy reflection and transmission)
    /// at many samples per pixel.
    Drt,
}

impl Mode {
    /// Short upper-case name, as the paper writes it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Rcs => "RCS",
            Mode::Wrt => "WRT",
            Mode::Drt => "DRT",
        }
    }
}

/// Which clock a benchmark's timings are read from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchClock {
    /// Wall-clock time of the render.
    #[default]
    Wall,
    /// CPU time of the render's worker threads, summed ([`RenderOutput::cpu`]): on a machine shared with other
    /// work it leaves out the time the render's threads waited for a core. On one thread it is the render's
    /// time on the core it had; on more it is the total work, not the time to the image.
    Cpu,
}

impl BenchClock {
    /// The name `--clock` takes.
    pub fn name(self) -> &'static str {
        match self {
            BenchClock::Wall => "wall",
            BenchClock::Cpu => "cpu",
        }
    }

    /// The seconds of `out` on this clock.
    ///
    /// # Errors
    /// [`Error::Setting`] for the CPU clock where the system does not give the threads' CPU time.
    pub fn seconds(self, out: &RenderOutput) -> Result<f64> {
        match self {
            BenchClock::Wall => Ok(out.elapsed.as_secs_f64()),
            BenchClock::Cpu => out.cpu.map(|d| d.as_secs_f64()).ok_or_else(|| {
                Error::Setting(
                    "bench: this system does not give threads' CPU time (/proc/thread-self/schedstat)".into(),
                )
            }),
        }
    }
}

impl std::str::FromStr for BenchClock {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<BenchClock, String> {
        match s {
            "wall" => Ok(BenchClock::Wall),
            "cpu" => Ok(BenchClock::Cpu),
            _ => Err(format!("unknown clock `{s}` (expected wall or cpu)")),
        }
    }
}

/// The kernels a benchmark traces with: one for packets, one for the single-ray baseline, so that packets are
/// measured against the fastest single-ray kernel and not against their own kernel fed one ray at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct BenchKernels {
    /// The kernel of every configuration whose packets hold more than one ray (camera packets of *single@P*
    /// included).
    #[serde(serialize_with = "kernel_name")]
    pub packets: Kernel,
    /// The kernel of the single-ray baseline (1x1).
    #[serde(serialize_with = "kernel_name")]
    pub single: Kernel,
}

impl BenchKernels {
    /// SIMD packets with the hybrid's fall-back to single rays ([`Kernel::Hybrid`], the fastest packet kernel
    /// measured in docs/kernels.md) against the BVH8 single-ray kernel ([`Kernel::Wide`], the fastest single-ray
    /// kernel).
    pub const FASTEST: BenchKernels = BenchKernels { packets: Kernel::Hybrid, single: Kernel::Wide };

    /// The kernel a configuration with packets of `rays` rays traces with.
    pub fn for_packet(self, rays: usize) -> Kernel {
        if rays > 1 {
            self.packets
        } else {
            self.single
        }
    }

    /// The name, with the SIMD path `isa`, of the kernel that a ray-type configuration with `packet` runs
    /// ([`Kernel::Auto`] resolved as the render resolves it): for report headers, which never say `auto`.
    pub fn label_for(self, packet: PacketShape, isa: crate::simd::Isa) -> String {
        let options = RenderOptions { kernel: self.for_packet(packet.rays()), packet, ..RenderOptions::default() };
        options.resolved_kernel(&Policy::RayType).label(isa)
    }
}

impl Default for BenchKernels {
    fn default() -> Self {
        BenchKernels::FASTEST
    }
}

fn kernel_name<S: serde::Serializer>(k: &Kernel, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(k.name())
}

/// A scene to benchmark, with the name the report gives it.
#[derive(Clone)]
pub struct BenchScene {
    /// Short name (the file stem).
    pub name: String,
    /// The scene as loaded.
    pub scene: Scene,
}

/// Everything a sweep varies and fixes.
#[derive(Clone, Debug, Serialize)]
pub struct BenchSettings {
    /// Image width; the height keeps each scene's aspect ratio.
    pub width: u32,
    /// Timed repetitions of every configuration (the median is reported).
    pub reps: usize,
    /// Worker threads (1 by default: the paper's figures are per core).
    pub threads: usize,
    /// Packet sizes swept besides the single-ray baseline (1x1).
    #[serde(serialize_with = "packet_names")]
    pub packets: Vec<PacketShape>,
    /// Modes swept.
    pub modes: Vec<Mode>,
    /// Whether this is a `--quick` smoke run (its numbers mean little).
    pub quick: bool,
    /// The quality every scene's BVH is built at.
    pub bvh_quality: BuildQuality,
    /// The traversal kernels: packets, and the single-ray baseline. The packet kernels count lanes (occupancy);
    /// the single-ray kernels leave the packet counters at 0.
    pub kernels: BenchKernels,
    /// The SIMD path of the BVH8 kernels.
    pub isa: Isa,
    /// The clock of the timings.
    pub clock: BenchClock,
}

/// One configuration's results.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    /// Scene name.
    pub scene: String,
    /// Image size rendered.
    pub width: u32,
    /// Image height rendered.
    pub height: u32,
    /// Mode.
    pub mode: Mode,
    /// Policy name.
    pub policy: String,
    /// Packet shape, `WxH`.
    pub packet: String,
    /// The traversal kernel the configuration ran, resolved, with its SIMD path for the BVH8 kernels
    /// (`hybrid/avx512`).
    pub kernel: String,
    /// Rays in the packet shape.
    pub packet_rays: usize,
    /// Samples per pixel.
    pub spp: u32,
    /// What a camera packet holds: `pixels` (a block of pixels at one sample) or `samples` (one pixel's samples).
    pub layout: String,
    /// Which table the measurement belongs to when a scene and mode appear more than once: empty for the main
    /// tables, `paper` for the conference room at the paper's settings, `table3` for Table 3.
    pub variant: String,
    /// Render seconds of every timed (uncounted) repetition, on the run's clock ([`BenchClock`]).
    pub seconds: Vec<f64>,
    /// Median of `seconds`.
    pub median_seconds: f64,
    /// Rays traced per render (identical across repetitions).
    pub rays: u64,
    /// Median Mrays/s.
    pub mrays_per_s: f64,
    /// Median seconds of the counted renders (one after each timed render), for the counting overhead.
    pub counted_seconds: f64,
    /// Statistics of the first counted render (every counted render gives the same counters).
    pub stats: Stats,
    /// The BVH traced (built once per scene and mode).
    pub bvh: BvhSummary,
}

/// Where a measurement sits: the scene (by name and as rendered), the mode and the table variant.
struct Row<'a> {
    name: &'a str,
    scene: &'a Scene,
    mode: Mode,
    variant: String,
}

impl Measurement {
    /// `config`'s measurement in `row`, traced with the kernel labelled `kernel`: the median, the rays and the
    /// Mrays/s derived once here for every table, from the timed `seconds`, the counted renders' median seconds
    /// and the counted render's statistics.
    fn new(
        row: Row,
        config: Config,
        kernel: String,
        seconds: Vec<f64>,
        counted: (f64, Stats),
        bvh: BvhSummary,
    ) -> Measurement {
        let (counted_seconds, stats) = counted;
        // At least one repetition (checked by every caller), so the list has a median.
        let median_seconds = median(&seconds).expect("reps >= 1");
        let rays = stats.total_rays();
        Measurement {
            scene: row.name.to_string(),
            width: row.scene.image.width,
            height: row.scene.image.height,
            mode: row.mode,
            policy: config.policy.name().to_string(),
            packet: config.packet.to_string(),
            kernel,
            packet_rays: config.packet.rays(),
            spp: row.scene.image.spp,
            layout: config.layout.name().to_string(),
            variant: row.variant,
            seconds,
            median_seconds,
            rays,
            mrays_per_s: rays as f64 / median_seconds.max(1e-12) / 1e6,
            counted_seconds,
            stats,
            bvh,
        }
    }
}

fn packet_names<S: serde::Serializer>(p: &[PacketShape], s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_seq(p.iter().map(|p| p.to_string()))
}

/// The configurations of one scene and mode: the single-ray baseline (every ray alone, 1x1), then each policy at
/// each packet size.
pub fn configs(settings: &BenchSettings) -> Vec<(Policy, PacketShape)> {
    let mut c = vec![(Policy::Single, PacketShape { width: 1, height: 1 })];
    for &p in settings.packets.iter().filter(|p| p.rays() > 1) {
        for policy in [Policy::Single, Policy::Runs, Policy::RayType] {
            c.push((policy, p));
        }
    }
    c
}

/// Runs the sweep. `log` receives one line per finished configuration.
///
/// Errors, before any render, when there is nothing to measure or no way to take a median: no scene, no mode, zero
/// repetitions or a zero width.
pub fn run(scenes: &[BenchScene], settings: &BenchSettings, log: &mut dyn FnMut(&str)) -> Result<Vec<Measurement>> {
    if settings.reps == 0 {
        return Err(Error::Setting("bench: the repetition count must be at least 1".into()));
    }
    if settings.width == 0 {
        return Err(Error::Setting("bench: the image width must be at least 1".into()));
    }
    if scenes.is_empty() || settings.modes.is_empty() {
        return Err(Error::Setting("bench: no scene or no mode to measure".into()));
    }
    for kernel in [settings.kernels.packets, settings.kernels.single] {
        RenderOptions { kernel, ..RenderOptions::default() }.resolved_kernel_checked(&Policy::RayType)?;
    }
    crate::simd::Arch::require(settings.isa)?;
    let mut out = Vec::new();
    for bs in scenes {
        for &mode in &settings.modes {
            // A distribution scene's RCS and WRT are those of its Whitted version; a Whitted scene is its own.
            let mut scene = if mode == Mode::Drt { bs.scene.clone() } else { whitted_version(&bs.scene) };
            let aspect = scene.image.height as f64 / scene.image.width.max(1) as f64;
            scene.image.width = settings.width;
            scene.image.height = ((settings.width as f64 * aspect).round() as u32).max(1);
            if mode == Mode::Rcs {
                scene.tree.max_depth = 0;
            }
            let mut renderer = Renderer::with_build_quality(&scene, settings.bvh_quality)?;
            renderer.set_isa(settings.isa)?;
            let configs = configs(settings);
            // The queues grow with the plan's branching, as `render`'s do; the capacity never changes the image.
            let base = |packet: PacketShape| RenderOptions {
                threads: settings.threads,
                kernel: settings.kernels.for_packet(packet.rays()),
                ..RenderOptions::for_plan(renderer.plan(), packet)
            };
            // Repetitions interleave the configurations, and each uncounted render is followed by a counted one, so
            // slow drift of the machine (or a neighbour's load) hits them all alike; the counted renders give the
            // statistics (identical every time) and the counting overhead.
            let mut counted = Vec::new();
            let mut seconds = vec![Vec::new(); configs.len()];
            let mut counted_seconds = vec![Vec::new(); configs.len()];
            for rep in 0..settings.reps {
                for (k, &(policy, packet)) in configs.iter().enumerate() {
                    seconds[k].push(settings.clock.seconds(&renderer.render(&policy, &base(packet))?)?);
                    let o = renderer.render(&policy, &RenderOptions { count_work: true, ..base(packet) })?;
                    counted_seconds[k].push(settings.clock.seconds(&o)?);
                    if rep == 0 {
                        counted.push(o);
                    }
                }
            }
            for (k, &(policy, packet)) in configs.iter().enumerate() {
                let m = Measurement::new(
                    Row { name: &bs.name, scene: &scene, mode, variant: String::new() },
                    Config { policy, packet, layout: PacketLayout::Pixels },
                    base(packet).resolved_kernel(&policy).label(renderer.bvh().isa()),
                    seconds[k].clone(),
                    (median(&counted_seconds[k]).expect("reps >= 1"), counted[k].stats.clone()),
                    renderer.bvh().stats().into(),
                );
                log(&format!(
                    "{:<16} {} {:<9} {:>5} {:<14}: {:>7.3} Mrays/s (median of {}, {} clock)",
                    m.scene,
                    m.mode.name(),
                    m.policy,
                    m.packet,
                    m.kernel,
                    m.mrays_per_s,
                    settings.reps,
                    settings.clock.name()
                ));
                out.push(m);
            }
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------------------------
// Distribution ray tracing (issue 9 §7): the paper's Tables 2 and 3 and Figure 7.

/// A configuration of one render: the assembly policy, the camera-packet shape and what a camera packet holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Assembly policy of the secondary rays.
    pub policy: Policy,
    /// Camera-ray packet (pixels, or one pixel's samples) and the largest secondary packet.
    pub packet: PacketShape,
    /// Pixels at one sample each, or one pixel's samples.
    pub layout: PacketLayout,
}

impl Config {
    /// Every ray alone: the single-ray baseline.
    pub const SINGLE: Config =
        Config { policy: Policy::Single, packet: PacketShape { width: 1, height: 1 }, layout: PacketLayout::Pixels };

    /// The render options of this configuration: the packet kernel of `kernels` for packets, its single-ray
    /// kernel for the 1x1 baseline.
    /// The queues grow with the plan's branching (see [`crate::plan::RenderPlan::queue_capacity`]), so scenes with
    /// many glossy children bench at every packet size; the capacity never changes the image.
    fn options(self, renderer: &Renderer, kernels: BenchKernels, threads: usize, count_work: bool) -> RenderOptions {
        let kernel = kernels.for_packet(self.packet.rays());
        RenderOptions {
            layout: self.layout,
            threads,
            count_work,
            kernel,
            ..RenderOptions::for_plan(renderer.plan(), self.packet)
        }
    }
}

/// The scene with every distribution effect turned into its Whitted counterpart, for the RCS and WRT columns of
/// the paper's Table 2 on a distribution scene: a pinhole, 1 spp, one ray per effect; each area light becomes a
/// point light at its centroid with the emitter's on-axis intensity (radiance times area) and its triangles leave
/// the scene (a point light on a surface would be shadowed by it); glossy materials become Whitted's Phong with a
/// mirror ray weighted `ks`; rough glass becomes smooth. A scene without distribution effects is returned as it is.
pub fn whitted_version(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.camera.aperture = 0.0;
    s.image.spp = 1;
    s.tree.light_samples = 1;
    s.tree.glossy_samples = 1;
    for m in &mut s.materials {
        match &m.material {
            Material::Glossy(g) => {
                m.material = Material::Phong(Phong { kd: g.kd, ks: g.ks, ns: g.ns, kr: g.ks, emission: g.emission });
            }
            Material::Dielectric(d) if d.is_rough() => {
                m.material = Material::Dielectric(Dielectric { roughness: 0.0, ..d.clone() });
            }
            _ => {}
        }
    }
    let mut emitters = vec![false; s.materials.len()];
    let mut lights = Vec::new();
    for light in &s.lights {
        match light {
            Light::Point(_) => lights.push(light.clone()),
            Light::Area(a) => {
                let (centroid, area) = emitter_centroid_and_area(&s, a.material);
                if area > 0.0 {
                    let radiance = s.materials[a.material as usize].material.emission();
                    lights.push(Light::Point(PointLight { position: centroid, intensity: radiance * area }));
                }
                emitters[a.material as usize] = true;
            }
        }
    }
    s.lights = lights;
    if !emitters.contains(&true) {
        return s;
    }
    let g = &s.geometry;
    let keep: Vec<usize> = (0..g.len()).filter(|&i| !emitters[g.material_of[i] as usize]).collect();
    let mut geometry = Geometry { positions: g.positions.clone(), normals: g.normals.clone(), ..Geometry::default() };
    for &i in &keep {
        geometry.indices.push(g.indices[i]);
        geometry.material_of.push(g.material_of[i]);
        geometry.normal_indices.push(g.normal_indices.get(i).copied().unwrap_or(Geometry::FLAT));
    }
    s.geometry = geometry;
    s
}

/// Area-weighted centroid and total area of the triangles of material `material`.
fn emitter_centroid_and_area(scene: &Scene, material: u32) -> (Vec3, f32) {
    let g = &scene.geometry;
    let (mut sum, mut area) = (Vec3::ZERO, 0.0);
    for i in (0..g.len()).filter(|&i| g.material_of[i] == material) {
        let [a, b, c] = g.triangle(i);
        let ai = 0.5 * (b - a).cross(c - a).length();
        sum += ai * (a + b + c) / 3.0;
        area += ai;
    }
    (if area > 0.0 { sum / area } else { Vec3::ZERO }, area)
}

/// Scales every area light's triangles about its centroid by `factor` (Figure 7's light size), keeping its
/// radiance. Vertices shared with other triangles move too, so this is meant for emitters of their own (the
/// `[[light]]` shapes of a scene file).
pub fn scale_area_lights(scene: &mut Scene, factor: f32) {
    for light in scene.lights.clone() {
        let Light::Area(a) = light else { continue };
        let (c, _) = emitter_centroid_and_area(scene, a.material);
        let g = &mut scene.geometry;
        let mut moved = vec![false; g.positions.len()];
        for i in (0..g.len()).filter(|&i| g.material_of[i] == a.material) {
            for v in g.indices[i] {
                if !std::mem::replace(&mut moved[v as usize], true) {
                    g.positions[v as usize] = c + factor * (g.positions[v as usize] - c);
                }
            }
        }
    }
}

/// Sets the exponent of every glossy material (Figure 7's glossy exponent).
pub fn set_glossy_exponent(scene: &mut Scene, ns: f32) {
    for m in &mut scene.materials {
        if let Material::Glossy(g) = &mut m.material {
            g.ns = ns;
        }
    }
}

/// What Figure 7 varies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Knob {
    /// Lens aperture, as a multiple of the scene's own (0 is a pinhole).
    Aperture,
    /// Size of every area light, as a multiple of its own (same radiance).
    LightSize,
    /// The Phong exponent of every glossy material.
    GlossyExponent,
}

impl Knob {
    /// All three, in the paper's order.
    pub const ALL: [Knob; 3] = [Knob::Aperture, Knob::LightSize, Knob::GlossyExponent];

    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Knob::Aperture => "lens aperture",
            Knob::LightSize => "light size",
            Knob::GlossyExponent => "glossy exponent",
        }
    }

    /// The values swept: multiples of the scene's own aperture and light size from 0 (pinhole) or a quarter to
    /// twice (the paper's "twice a reasonable size"), exponents from 16 to 4096.
    pub fn values(self) -> &'static [f32] {
        match self {
            Knob::Aperture => &[0.0, 0.5, 1.0, 1.5, 2.0],
            Knob::LightSize => &[0.25, 0.5, 1.0, 1.5, 2.0],
            Knob::GlossyExponent => &[16.0, 64.0, 256.0, 1024.0, 4096.0],
        }
    }

    /// `scene` with this knob at `value`.
    pub fn apply(self, scene: &Scene, value: f32) -> Scene {
        let mut s = scene.clone();
        match self {
            Knob::Aperture => s.camera.aperture = scene.camera.aperture * value,
            Knob::LightSize => scale_area_lights(&mut s, value),
            Knob::GlossyExponent => set_glossy_exponent(&mut s, value),
        }
        s
    }
}

/// One point of Figure 7: the work counters of one counted render.
#[derive(Clone, Debug, Serialize)]
pub struct SweepPoint {
    /// Scene name.
    pub scene: String,
    /// The knob turned.
    pub knob: Knob,
    /// Its value (a multiple of the scene's own for aperture and light size; the exponent itself).
    pub value: f32,
    /// Policy name.
    pub policy: String,
    /// Packet shape, `WxH`.
    pub packet: String,
    /// The counted render's statistics.
    pub stats: Stats,
}

/// Everything the DRT benchmark varies and fixes.
#[derive(Clone, Debug, Serialize)]
pub struct DrtSettings {
    /// Image width of the timed renders (every mode); the height keeps each scene's aspect.
    pub width: u32,
    /// Timed repetitions of every configuration (the median is reported).
    pub reps: usize,
    /// Worker threads.
    pub threads: usize,
    /// Samples per pixel of the DRT column of Table 2 (the paper's 64).
    pub spp: u32,
    /// The packet of Table 2 and of the layout comparison (the paper's 8x8).
    #[serde(serialize_with = "packet_name")]
    pub packet: PacketShape,
    /// Table 3's sample counts; each is traced as a square packet of one pixel's samples (4 -> 2x2, ...).
    pub table3_spp: Vec<u32>,
    /// Image width of Figure 7's counted renders.
    pub sweep_width: u32,
    /// Samples per pixel of Figure 7's renders.
    pub sweep_spp: u32,
    /// Whether this is a `--quick` smoke run.
    pub quick: bool,
    /// The traversal kernels of every render (Figure 7's counted renders take the packet kernel).
    pub kernels: BenchKernels,
    /// The clock of the timings.
    pub clock: BenchClock,
    /// The sampler of every render (`bench --drt --sampler`), or `None` for each scene's own; the results name
    /// each scene's ([`DrtResults::samplers`]).
    #[serde(serialize_with = "sampler_key")]
    pub sampler: Option<SamplerKind>,
}

fn sampler_key<S: serde::Serializer>(k: &Option<SamplerKind>, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(k.map_or("scene", |k| k.key()))
}

fn packet_name<S: serde::Serializer>(p: &PacketShape, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&p.to_string())
}

impl DrtSettings {
    /// The defaults of `raystream bench --drt` (or of `--quick`).
    pub fn new(quick: bool) -> DrtSettings {
        DrtSettings {
            width: if quick { 16 } else { 128 },
            reps: if quick { 1 } else { 3 },
            threads: 1,
            spp: if quick { 16 } else { 64 },
            packet: if quick { PacketShape { width: 4, height: 4 } } else { PacketShape { width: 8, height: 8 } },
            table3_spp: if quick { vec![4, 16] } else { vec![4, 16, 64] },
            sweep_width: if quick { 16 } else { 64 },
            sweep_spp: if quick { 4 } else { 16 },
            quick,
            kernels: BenchKernels::FASTEST,
            clock: BenchClock::Wall,
            sampler: None,
        }
    }
}

/// The results of [`run_drt`].
#[derive(Clone, Debug, Serialize)]
pub struct DrtResults {
    /// Table 2 (modes RCS, WRT and DRT per scene), the paper-settings conference room, the packet-layout comparison
    /// and Table 3, each a timed configuration. `variant` tells them apart.
    pub measurements: Vec<Measurement>,
    /// Figure 7.
    pub sweeps: Vec<SweepPoint>,
    /// Each scene's render plan, as printed at the start of a render.
    pub plans: Vec<(String, String)>,
    /// Each scene's sampler, by its versioned name ([`SamplerKind::name`]).
    pub samplers: Vec<(String, String)>,
}

/// The scene at `width` pixels wide, its aspect kept.
fn resized(scene: &Scene, width: u32) -> Scene {
    let mut s = scene.clone();
    let aspect = s.image.height as f64 / s.image.width.max(1) as f64;
    s.image.width = width;
    s.image.height = ((width as f64 * aspect).round() as u32).max(1);
    s
}

/// Times `configs` on `renderer` (`reps` interleaved repetitions, each uncounted render followed by a counted
/// one) and returns one [`Measurement`] per configuration.
#[allow(clippy::too_many_arguments)] // the labels of one table row; a struct for them would be used once
fn measure(
    renderer: &Renderer,
    scene: &Scene,
    name: &str,
    mode: Mode,
    variant: &str,
    configs: &[Config],
    settings: &DrtSettings,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<Measurement>> {
    let (reps, threads, kernels, clock) = (settings.reps, settings.threads, settings.kernels, settings.clock);
    let mut seconds = vec![Vec::new(); configs.len()];
    let mut counted_seconds = vec![Vec::new(); configs.len()];
    let mut counted = Vec::new();
    for rep in 0..reps {
        for (k, c) in configs.iter().enumerate() {
            seconds[k]
                .push(clock.seconds(&renderer.render(&c.policy, &c.options(renderer, kernels, threads, false))?)?);
            let o = renderer.render(&c.policy, &c.options(renderer, kernels, threads, true))?;
            counted_seconds[k].push(clock.seconds(&o)?);
            if rep == 0 {
                counted.push(o);
            }
        }
    }
    let mut out = Vec::new();
    for (k, c) in configs.iter().enumerate() {
        let m = Measurement::new(
            Row { name, scene, mode, variant: variant.to_string() },
            *c,
            c.options(renderer, kernels, threads, false).resolved_kernel(&c.policy).label(renderer.bvh().isa()),
            seconds[k].clone(),
            (median(&counted_seconds[k]).expect("reps >= 1"), counted[k].stats.clone()),
            renderer.bvh().stats().into(),
        );
        log(&format!(
            "{:<15} {} {:<8} {:>3} spp {:<9} {:>5} {:<7}: {:>7.3} Mrays/s",
            m.scene,
            m.mode.name(),
            m.variant,
            m.spp,
            m.policy,
            m.packet,
            m.layout,
            m.mrays_per_s
        ));
        out.push(m);
    }
    Ok(out)
}

/// The packet of `spp` samples of one pixel: the square of side `sqrt(spp)` when it is one (4 -> 2x2), else the
/// widest `W x H` with `W * H = spp` and `W >= H`.
pub fn pixel_packet(spp: u32) -> Option<PacketShape> {
    let mut h = (spp as f64).sqrt() as u32;
    while h > 1 && !spp.is_multiple_of(h) {
        h -= 1;
    }
    PacketShape::new(spp / h.max(1), h.max(1))
}

/// Runs the DRT benchmark: for every scene, Table 2 (RCS and WRT on [`whitted_version`] of the scene at 1 spp,
/// DRT on the scene itself at `settings.spp` with one pixel's samples per packet; single rays, runs and ray type);
/// the packet-layout comparison (DRT, ray type: one pixel's samples against a block of pixels at one sample each);
/// for the conference room, the paper's own settings (depth 5, no ray-tree attenuation) in WRT and DRT. Then, on
/// `focus` (the conference room when present): Table 3 (DRT at each of `table3_spp`, one pixel per packet, single
/// rays against runs and ray type) and Figure 7 (counted renders only: tests per ray against each [`Knob`], ray
/// type against runs).
pub fn run_drt(scenes: &[BenchScene], settings: &DrtSettings, log: &mut dyn FnMut(&str)) -> Result<DrtResults> {
    if settings.reps == 0 || settings.width == 0 || settings.sweep_width == 0 {
        return Err(Error::Setting("bench: repetitions and widths must be at least 1".into()));
    }
    if scenes.is_empty() {
        return Err(Error::Setting("bench: no scene to measure".into()));
    }
    let threads = settings.threads;
    for kernel in [settings.kernels.packets, settings.kernels.single] {
        RenderOptions { kernel, ..RenderOptions::default() }.resolved_kernel_checked(&Policy::RayType)?;
    }
    let drt_packet = pixel_packet(settings.spp)
        .filter(|p| p.rays() <= crate::ray::MAX_PACKET)
        .ok_or_else(|| Error::Setting(format!("bench: {} spp is not one packet of one pixel", settings.spp)))?;
    let pixels = |policy| Config { policy, packet: settings.packet, layout: PacketLayout::Pixels };
    let samples = |policy, packet| Config { policy, packet, layout: PacketLayout::Samples };
    let mut results =
        DrtResults { measurements: Vec::new(), sweeps: Vec::new(), plans: Vec::new(), samplers: Vec::new() };
    let chosen: Vec<BenchScene>;
    let scenes = match settings.sampler {
        Some(kind) => {
            chosen = scenes
                .iter()
                .map(|bs| {
                    let mut bs = bs.clone();
                    bs.scene.image.sampler = kind;
                    bs
                })
                .collect();
            &chosen[..]
        }
        None => scenes,
    };
    for bs in scenes {
        results.samplers.push((bs.name.clone(), bs.scene.image.sampler.name().to_string()));
        let drt = {
            let mut s = resized(&bs.scene, settings.width);
            s.image.spp = settings.spp;
            s
        };
        let renderer = Renderer::new(&drt)?;
        results.plans.push((bs.name.clone(), renderer.plan().summary()));
        let whitted = whitted_version(&drt);
        let mut rcs = whitted.clone();
        rcs.tree.max_depth = 0;
        let whitted_configs = [Config::SINGLE, pixels(Policy::Runs), pixels(Policy::RayType)];
        for (mode, s) in [(Mode::Rcs, &rcs), (Mode::Wrt, &whitted)] {
            let r = Renderer::new(s)?;
            results.measurements.extend(measure(&r, s, &bs.name, mode, "", &whitted_configs, settings, log)?);
        }
        let drt_configs = [
            Config::SINGLE,
            samples(Policy::Runs, drt_packet),
            samples(Policy::RayType, drt_packet),
            pixels(Policy::RayType),
        ];
        results.measurements.extend(measure(&renderer, &drt, &bs.name, Mode::Drt, "", &drt_configs, settings, log)?);
        if bs.name.starts_with("conference") {
            // Table 1 of the paper: "all surfaces are reflective and we use a maximum bounce depth of 5 without ray
            // tree attenuation".
            let paper = |s: &Scene| {
                let mut s = s.clone();
                s.tree.max_depth = 5;
                s.tree.cutoff = 0.0;
                s
            };
            let (w, d) = (paper(&whitted), paper(&drt));
            let rw = Renderer::new(&w)?;
            results.measurements.extend(measure(
                &rw,
                &w,
                &bs.name,
                Mode::Wrt,
                "paper",
                &whitted_configs,
                settings,
                log,
            )?);
            let rd = Renderer::new(&d)?;
            results.measurements.extend(measure(
                &rd,
                &d,
                &bs.name,
                Mode::Drt,
                "paper",
                &drt_configs[..3],
                settings,
                log,
            )?);
        }
    }
    let focus = scenes.iter().find(|s| s.name.starts_with("conference")).unwrap_or(&scenes[0]);
    for &spp in &settings.table3_spp {
        let Some(packet) = pixel_packet(spp).filter(|p| p.rays() <= crate::ray::MAX_PACKET) else { continue };
        let mut s = resized(&focus.scene, settings.width);
        s.image.spp = spp;
        let r = Renderer::new(&s)?;
        let configs = [Config::SINGLE, samples(Policy::Runs, packet), samples(Policy::RayType, packet)];
        results.measurements.extend(measure(&r, &s, &focus.name, Mode::Drt, "table3", &configs, settings, log)?);
    }
    let base = {
        let mut s = resized(&focus.scene, settings.sweep_width);
        s.image.spp = settings.sweep_spp;
        s
    };
    let sweep_packet = pixel_packet(settings.sweep_spp).unwrap_or(PacketShape { width: 1, height: 1 });
    for knob in Knob::ALL {
        for &value in knob.values() {
            let s = knob.apply(&base, value);
            let r = Renderer::new(&s)?;
            for policy in [Policy::RayType, Policy::Runs] {
                let c = samples(policy, sweep_packet);
                let o = r.render(&c.policy, &c.options(&r, settings.kernels, threads, true))?;
                let t = o.stats.total();
                log(&format!(
                    "{:<15} fig. 7 {:<15} {value:>7}: {:<9} {:.1} box, {:.1} prim per ray",
                    focus.name,
                    knob.name(),
                    policy.name(),
                    t.box_tests_per_ray(),
                    t.prim_tests_per_ray()
                ));
                results.sweeps.push(SweepPoint {
                    scene: focus.name.clone(),
                    knob,
                    value,
                    policy: policy.name().to_string(),
                    packet: sweep_packet.to_string(),
                    stats: o.stats,
                });
            }
        }
    }
    Ok(results)
}

// ---------------------------------------------------------------------------------------------------------------
// Camera paths (issue 11 §4): the sweep at several frames along a scene's animation, so that policy comparisons are
// not tuned to one view.

/// One frame of a camera-path benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct PathFrame {
    /// The frame number (the animation's time).
    pub frame: u32,
    /// What the frame did to the BVH: `build`, `refit` or `rebuild` with the SAH ratio (the geometry moved), or
    /// `kept` (only the camera moved): [`crate::render::FrameUpdate::label`].
    pub bvh_update: String,
    /// Seconds of that update.
    pub bvh_update_seconds: f64,
    /// Every configuration of [`configs`] at this frame (`variant` is `frame N`).
    pub measurements: Vec<Measurement>,
}

/// `count` frames spread evenly over `first..=last` (both ends included when `count >= 2`), without repeats.
pub fn path_frames(first: u32, last: u32, count: u32) -> Vec<u32> {
    let span = u64::from(last.saturating_sub(first));
    let mut out: Vec<u32> = (0..u64::from(count.max(1)))
        .map(|k| first + if count <= 1 { 0 } else { (span * k / u64::from(count - 1)) as u32 })
        .collect();
    out.dedup();
    out
}

/// Runs the sweep of [`run`] (policies and packet sizes, one mode: the scene as it is, `DRT` when it samples
/// anything, else `WRT`) at each of `frames` of `animation` posing `bs.scene`, the BVH rebuilt only when the geometry
/// moved. `deformations` holds the mesh-sequence files of those frames ([`Animation::load_sequences`]).
///
/// [`Animation::load_sequences`]: crate::scene::motion::Animation::load_sequences
pub fn run_camera_path(
    bs: &BenchScene,
    animation: &crate::scene::motion::Animation,
    deformations: &crate::scene::motion::Deformations,
    frames: &[u32],
    settings: &BenchSettings,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<PathFrame>> {
    if settings.reps == 0 || settings.width == 0 || frames.is_empty() {
        return Err(Error::Setting("bench: the camera path needs a frame, a width and a repetition".into()));
    }
    for kernel in [settings.kernels.packets, settings.kernels.single] {
        RenderOptions { kernel, ..RenderOptions::default() }.resolved_kernel_checked(&Policy::RayType)?;
    }
    crate::simd::Arch::require(settings.isa)?;
    let mut scene = resized(&bs.scene, settings.width);
    let mut renderer: Option<Renderer> = None;
    let mut out = Vec::with_capacity(frames.len());
    for &frame in frames {
        let moved = animation.pose(&mut scene, frame, deformations);
        let first = renderer.is_none();
        let update = crate::render::follow_frame(&mut renderer, &scene, moved, settings.bvh_quality)?;
        if first {
            renderer.as_mut().expect("built").set_isa(settings.isa)?;
        }
        let (update, update_seconds) = (update.label(), update.time.as_secs_f64());
        let renderer = renderer.as_ref().expect("set above");
        let mode = if renderer.plan().effects.samples_anything() { Mode::Drt } else { Mode::Wrt };
        let configs = configs(settings);
        let base = |packet: PacketShape| RenderOptions {
            threads: settings.threads,
            kernel: settings.kernels.for_packet(packet.rays()),
            ..RenderOptions::for_plan(renderer.plan(), packet)
        };
        let mut measurements = Vec::with_capacity(configs.len());
        for &(policy, packet) in &configs {
            // As in `run`: each timed render followed by a counted one, the counted seconds a median on the clock.
            let (mut seconds, mut counted_seconds) = (Vec::with_capacity(settings.reps), Vec::new());
            let mut stats = None;
            for _ in 0..settings.reps {
                seconds.push(settings.clock.seconds(&renderer.render(&policy, &base(packet))?)?);
                let counted = renderer.render(&policy, &RenderOptions { count_work: true, ..base(packet) })?;
                counted_seconds.push(settings.clock.seconds(&counted)?);
                stats.get_or_insert(counted.stats);
            }
            measurements.push(Measurement::new(
                Row { name: &bs.name, scene: &scene, mode, variant: format!("frame {frame}") },
                Config { policy, packet, layout: PacketLayout::Pixels },
                base(packet).resolved_kernel(&policy).label(renderer.bvh().isa()),
                seconds,
                (median(&counted_seconds).expect("reps >= 1"), stats.expect("reps >= 1")),
                renderer.bvh().stats().into(),
            ));
        }
        let best = measurements.iter().max_by(|a, b| a.mrays_per_s.total_cmp(&b.mrays_per_s));
        if let Some(b) = best {
            log(&format!(
                "{:<16} frame {frame:>5} (BVH {update} {update_seconds:.3} s): best {} {} at {:.3} Mrays/s",
                bs.name, b.policy, b.packet, b.mrays_per_s
            ));
        }
        out.push(PathFrame { frame, bvh_update: update, bvh_update_seconds: update_seconds, measurements });
    }
    Ok(out)
}
