//! `raystream bench --shutter-sweep SCENE`: the paper's Figure 7 shutter-time sweep. Box and primitive tests per ray
//! and Mrays/s against the time the shutter stays open, ray-type policy against runs, on a scene whose geometry
//! moves (the moving pool hall): the longer the shutter, the larger the boxes the moving triangles sweep, and the
//! more of them every ray tests (Boulos et al. found the cost "non-linear" in shutter time). The shortest shutter
//! is closed: no time is drawn and nothing is blurred, the baseline of the blur's cost.

use std::fmt::Write as _;

use raystream::bench::{BenchClock, BenchKernels};
use raystream::generate::PacketShape;
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::motion::{Animation, Deformations};
use raystream::scene::Scene;
use raystream::{Error, Result};
use serde::Serialize;

use super::machine::Machine;
use super::svg::{Chart, Series, XAxis, PALETTE};

/// The files the shutter sweep writes.
pub const SHUTTER_REPORT_FILES: [&str; 3] = ["shutter-sweep.md", "shutter-sweep.json", "fig7_shutter.svg"];

/// How long the shutter stays open at each point of the sweep, in frames (it opens at the frame's time).
pub const SHUTTER_TIMES: [f32; 6] = [0.0, 0.0625, 0.125, 0.25, 0.5, 1.0];

/// The sweep's settings.
#[derive(Clone, Debug)]
pub struct ShutterSettings {
    /// Image width; the height keeps the scene's aspect.
    pub width: u32,
    /// Samples per pixel (the scene's own are replaced).
    pub spp: u32,
    /// Timed repetitions per point; the median is reported.
    pub reps: usize,
    /// Worker threads.
    pub threads: usize,
    /// The packet kernel.
    pub kernels: BenchKernels,
    /// The packet shape of both policies.
    pub packet: PacketShape,
    /// The clock.
    pub clock: BenchClock,
    /// The shutter lengths.
    pub shutters: Vec<f32>,
    /// A smoke run.
    pub quick: bool,
    /// The SIMD path of the BVH8 kernels.
    pub isa: raystream::simd::Isa,
}

/// One point of the sweep: a shutter length and a policy.
#[derive(Clone, Debug, Serialize)]
pub struct ShutterPoint {
    /// Shutter length in frames (open at 0, close at this).
    pub shutter: f32,
    /// Policy name.
    pub policy: String,
    /// Triangles that move over the shutter (0 with it closed).
    pub moving_triangles: usize,
    /// Nodes of the motion BVHs (over every segment).
    pub motion_nodes: usize,
    /// Rays traced.
    pub rays: u64,
    /// Box tests per ray, static and moving trees together.
    pub box_tests_per_ray: f64,
    /// Primitive tests per ray, static and moving trees together.
    pub prim_tests_per_ray: f64,
    /// Median seconds of the timed renders.
    pub median_seconds: f64,
    /// Rays over the median seconds, in millions.
    pub mrays_per_s: f64,
    /// Every timed repetition's seconds.
    pub seconds: Vec<f64>,
}

/// Runs the sweep on `scene` posed at the first frame of `animation` (`deformations` holding its mesh-sequence
/// files), the shutter opening at that frame's time and closing each of `settings.shutters` later.
///
/// # Errors
/// A render's, or a sweep with nothing to measure.
pub fn run(
    scene: &Scene,
    animation: &Animation,
    deformations: &Deformations,
    settings: &ShutterSettings,
    log: &mut dyn FnMut(&str),
) -> Result<Vec<ShutterPoint>> {
    if settings.reps == 0 || settings.shutters.is_empty() {
        return Err(Error::Setting("bench --shutter-sweep needs a repetition and a shutter".into()));
    }
    if !animation.geometry_moves() {
        return Err(Error::Setting("bench --shutter-sweep needs a scene whose geometry moves".into()));
    }
    let frame = animation.frames.map_or(0, |f| f.0);
    let mut base = scene.clone();
    let aspect = base.image.height as f32 / base.image.width.max(1) as f32;
    base.image.width = settings.width;
    base.image.height = ((settings.width as f32 * aspect).round() as u32).max(1);
    base.image.spp = settings.spp;
    let mut out = Vec::new();
    for &shutter in &settings.shutters {
        let mut a = animation.clone();
        a.shutter.open = 0.0;
        a.shutter.close = shutter;
        let mut posed = base.clone();
        a.pose(&mut posed, frame, deformations);
        let mut renderer = Renderer::new(&posed)?;
        renderer.set_isa(settings.isa)?;
        let (moving, nodes) = renderer.motion().map_or((0, 0), |m| (m.len(), m.nodes()));
        for policy in [Policy::RayType, Policy::Runs] {
            let options = RenderOptions {
                threads: settings.threads,
                kernel: settings.kernels.for_packet(settings.packet.rays()),
                ..RenderOptions::for_plan(renderer.plan(), settings.packet)
            };
            if options.resolved_kernel(&policy).uses_wide_tree() {
                renderer.bvh().wide();
            }
            let mut seconds = Vec::with_capacity(settings.reps);
            for _ in 0..settings.reps {
                seconds.push(settings.clock.seconds(&renderer.render(&policy, &options)?)?);
            }
            let counted = renderer.render(&policy, &RenderOptions { count_work: true, ..options })?;
            let total = counted.stats.total();
            let median = raystream::stats::median(&seconds).unwrap_or(f64::NAN);
            let rays = counted.stats.total_rays();
            let point = ShutterPoint {
                shutter,
                policy: policy.name().to_string(),
                moving_triangles: moving,
                motion_nodes: nodes,
                rays,
                box_tests_per_ray: total.box_tests_per_ray(),
                prim_tests_per_ray: total.prim_tests_per_ray(),
                median_seconds: median,
                mrays_per_s: rays as f64 / median.max(1e-12) / 1e6,
                seconds,
            };
            log(&format!(
                "shutter {shutter:>6}: {:<8} {moving:>6} moving, {:.1} box / {:.1} prim tests per ray, {:.3} Mrays/s",
                point.policy, point.box_tests_per_ray, point.prim_tests_per_ray, point.mrays_per_s
            ));
            out.push(point);
        }
    }
    Ok(out)
}

/// `shutter-sweep.md`, `shutter-sweep.json` and `fig7_shutter.svg` for the sweep on `scene`.
pub fn report(
    machine: &Machine,
    settings: &ShutterSettings,
    scene: &str,
    points: &[ShutterPoint],
) -> Vec<(&'static str, Vec<u8>)> {
    let mut md = String::new();
    let _ = writeln!(md, "# Shutter-time sweep: {scene}\n");
    let packet_kernel = settings.kernels.label_for(settings.packet, settings.isa);
    let _ = writeln!(
        md,
        "{} ({} cores), commit {}; {} pixels wide at {} spp, packets {} on {}, {} clock, {} thread(s), median of {} \
         repetition(s) per point. The shutter opens at the frame's time and closes the given number of frames \
         later; 0 is a closed shutter (no time drawn, nothing blurred).{}\n",
        machine.cpu,
        machine.cores,
        machine.commit,
        settings.width,
        settings.spp,
        settings.packet,
        packet_kernel,
        settings.clock.name(),
        settings.threads,
        settings.reps,
        if settings.quick { " A --quick smoke run: its numbers mean little." } else { "" }
    );
    let _ = writeln!(
        md,
        "| shutter | policy | moving triangles | motion BVH nodes | rays | box tests/ray | prim tests/ray | Mrays/s | \
         vs closed |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for p in points {
        let closed = points.iter().find(|q| q.policy == p.policy && q.shutter == 0.0).map(|q| q.mrays_per_s);
        let ratio = closed.map_or("".into(), |c| format!("{:.2}x", p.mrays_per_s / c.max(1e-12)));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.1} | {:.1} | {:.3} | {ratio} |",
            p.shutter,
            p.policy,
            p.moving_triangles,
            p.motion_nodes,
            p.rays,
            p.box_tests_per_ray,
            p.prim_tests_per_ray,
            p.mrays_per_s
        );
    }
    let xs: Vec<String> = settings.shutters.iter().map(|s| s.to_string()).collect();
    let mut series = Vec::new();
    for (k, policy) in ["ray-type", "runs"].into_iter().enumerate() {
        let get = |f: fn(&ShutterPoint) -> f64| -> Vec<Option<f64>> {
            settings
                .shutters
                .iter()
                .map(|&s| points.iter().find(|p| p.policy == policy && p.shutter == s).map(f))
                .collect()
        };
        series.push(Series::categorical(format!("{policy} box"), &get(|p| p.box_tests_per_ray), PALETTE[k], false));
        series.push(Series::categorical(format!("{policy} prim"), &get(|p| p.prim_tests_per_ray), PALETTE[k], true));
    }
    let svg = Chart {
        title: format!("Fig. 7: tests per ray vs shutter time ({scene}, {})", settings.packet),
        x_label: "shutter open (frames)".into(),
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render();
    let json = serde_json::to_vec_pretty(points).unwrap_or_default();
    vec![
        (SHUTTER_REPORT_FILES[0], md.into_bytes()),
        (SHUTTER_REPORT_FILES[1], json),
        (SHUTTER_REPORT_FILES[2], svg.into_bytes()),
    ]
}
