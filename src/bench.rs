//! The assembly-policy benchmark behind `raystream bench`, as measurement: [`run`] sweeps policies, packet sizes,
//! scenes and rendering modes, times each configuration a few times (medians), counts the work once per
//! configuration, and returns the [`Measurement`]s. Writing them up (Markdown tables in the shape of Boulos et al.
//! 2007's, SVG figures, the machine's description) is the `raystream` binary's business, not the library's.
//!
//! Policies are compared as ratios within one run, on one machine, with the same rays: the image (and so the ray
//! set) is identical whatever the policy or packet size.

use serde::Serialize;

use crate::error::{Error, Result};
use crate::generate::PacketShape;
use crate::policy::{AssemblyPolicy, Policy};
use crate::render::{RenderOptions, Renderer};
use crate::scene::Scene;
use crate::simd::Isa;
use crate::stats::{median, Stats};
use crate::traverse::Kernel;

/// Rendering mode of the paper's Table 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Mode {
    /// Ray casting with shadows: camera rays and their shadow rays only (`max_depth` 0).
    Rcs,
    /// Whitted ray tracing to the scene's own `max_depth`.
    Wrt,
}

impl Mode {
    /// Short upper-case name, as the paper writes it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Rcs => "RCS",
            Mode::Wrt => "WRT",
        }
    }
}

/// A scene to benchmark, with the name the report gives it.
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
    /// The traversal kernel of every render. [`Kernel::Packet`] is the paper's packet tracer, whose occupancy
    /// the figures show; the single-ray kernels leave the packet counters at 0.
    pub kernel: Kernel,
    /// The SIMD path of the wide kernel.
    pub isa: Isa,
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
    /// Rays in the packet shape.
    pub packet_rays: usize,
    /// Render seconds of every timed (uncounted) repetition.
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
    RenderOptions { kernel: settings.kernel, ..RenderOptions::default() }.resolved_kernel_checked()?;
    crate::simd::Arch::require(settings.isa)?;
    let mut out = Vec::new();
    for bs in scenes {
        for &mode in &settings.modes {
            let mut scene = bs.scene.clone();
            let aspect = scene.image.height as f64 / scene.image.width.max(1) as f64;
            scene.image.width = settings.width;
            scene.image.height = ((settings.width as f64 * aspect).round() as u32).max(1);
            if mode == Mode::Rcs {
                scene.tree.max_depth = 0;
            }
            let mut renderer = Renderer::new(&scene)?;
            renderer.set_isa(settings.isa)?;
            let configs = configs(settings);
            let base = |packet| RenderOptions {
                packet,
                threads: settings.threads,
                kernel: settings.kernel,
                ..RenderOptions::default()
            };
            // Repetitions interleave the configurations, and each uncounted render is followed by a counted one, so
            // slow drift of the machine (or a neighbour's load) hits them all alike; the counted renders give the
            // statistics (identical every time) and the counting overhead.
            let mut counted = Vec::new();
            let mut seconds = vec![Vec::new(); configs.len()];
            let mut counted_seconds = vec![Vec::new(); configs.len()];
            for rep in 0..settings.reps {
                for (k, &(policy, packet)) in configs.iter().enumerate() {
                    seconds[k].push(renderer.render(&policy, &base(packet))?.elapsed.as_secs_f64());
                    let o = renderer.render(&policy, &RenderOptions { count_work: true, ..base(packet) })?;
                    counted_seconds[k].push(o.elapsed.as_secs_f64());
                    if rep == 0 {
                        counted.push(o);
                    }
                }
            }
            for (k, &(policy, packet)) in configs.iter().enumerate() {
                let c = &counted[k];
                let rays = c.stats.total_rays();
                // At least one repetition (checked above), so every list has a median.
                let med = median(&seconds[k]).expect("reps >= 1");
                let m = Measurement {
                    scene: bs.name.clone(),
                    width: scene.image.width,
                    height: scene.image.height,
                    mode,
                    policy: policy.name().to_string(),
                    packet: packet.to_string(),
                    packet_rays: packet.rays(),
                    seconds: seconds[k].clone(),
                    median_seconds: med,
                    rays,
                    mrays_per_s: rays as f64 / med.max(1e-12) / 1e6,
                    counted_seconds: median(&counted_seconds[k]).expect("reps >= 1"),
                    stats: c.stats.clone(),
                };
                log(&format!(
                    "{:<16} {} {:<9} {:>5}: {:>7.3} Mrays/s (median of {})",
                    m.scene,
                    m.mode.name(),
                    m.policy,
                    m.packet,
                    m.mrays_per_s,
                    settings.reps
                ));
                out.push(m);
            }
        }
    }
    Ok(out)
}
