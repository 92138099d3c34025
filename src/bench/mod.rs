//! The assembly-policy benchmark behind `raystream bench`: sweeps policies, packet sizes, scenes and rendering
//! modes, times each configuration a few times (medians), counts the work once per configuration, and writes a
//! report folder with Markdown tables in the shape of Boulos et al. 2007's and SVG figures.
//!
//! Policies are compared as ratios within one run, on one machine, with the same rays: the image (and so the ray
//! set) is identical whatever the policy or packet size.

pub mod svg;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::generate::PacketShape;
use crate::policy::{AssemblyPolicy, Policy};
use crate::render::{RenderOptions, Renderer};
use crate::scene::Scene;
use crate::stats::{BounceStats, Stats};
use crate::stream::RayType;
use svg::{line_chart, Scale, Series, PALETTE};

/// The machine and build a report was made on.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// CPU model, from `/proc/cpuinfo` ("unknown" elsewhere).
    pub cpu: String,
    /// Logical cores the process may use.
    pub cores: usize,
    /// `git rev-parse HEAD` of the working directory, `-dirty` appended when the tree has changes; "unknown"
    /// without git.
    pub commit: String,
    /// `release` or `debug` (from `debug_assertions`).
    pub profile: &'static str,
    /// SIMD target features the binary was compiled for (set by `-C target-cpu=native`, for instance).
    pub target_features: Vec<&'static str>,
    /// `RUSTFLAGS` seen when the crate was compiled, if cargo passed it on; usually not, hence the features.
    pub rustflags: Option<&'static str>,
}

impl Machine {
    /// Reads the CPU model, core count and commit, and the compiled-in build flags.
    pub fn detect() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|s| s.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .args(args)
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let commit = match git(&["rev-parse", "HEAD"]) {
            Some(c) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
                Some(s) if !s.is_empty() => format!("{c}-dirty"),
                _ => c,
            },
            None => "unknown".into(),
        };
        let mut target_features = Vec::new();
        macro_rules! feature {
            ($($f:literal),*) => {$( if cfg!(target_feature = $f) { target_features.push($f); } )*};
        }
        feature!("sse2", "sse4.1", "sse4.2", "avx", "avx2", "fma", "bmi2", "avx512f", "avx512vl");
        Machine {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            commit,
            profile: if cfg!(debug_assertions) { "debug" } else { "release" },
            target_features,
            rustflags: option_env!("RUSTFLAGS"),
        }
    }
}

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

fn spread(v: &[f64]) -> f64 {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    if lo > 0.0 {
        hi / lo
    } else {
        1.0
    }
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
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
pub fn run(scenes: &[BenchScene], settings: &BenchSettings, log: &mut dyn FnMut(&str)) -> Result<Vec<Measurement>> {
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
            let renderer = Renderer::new(&scene)?;
            let configs = configs(settings);
            let base = |packet| RenderOptions { packet, threads: settings.threads, ..RenderOptions::default() };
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
                let med = median(&seconds[k]);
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
                    counted_seconds: median(&counted_seconds[k]),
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

fn find<'a>(ms: &'a [Measurement], scene: &str, mode: Mode, policy: &str, packet: &str) -> Option<&'a Measurement> {
    ms.iter().find(|m| m.scene == scene && m.mode == mode && m.policy == policy && m.packet == packet)
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// The files a report consists of.
pub const REPORT_FILES: [&str; 5] =
    ["report.md", "results.json", "fig6_tests_vs_packet.svg", "fig8_tests_vs_depth.svg", "coherence.svg"];

/// Writes the report folder: `report.md`, `results.json` and the SVG figures. `notes` are printed near the top
/// (skipped scenes, for instance). Returns the files written.
pub fn write_report(
    dir: &Path,
    machine: &Machine,
    settings: &BenchSettings,
    notes: &[String],
    ms: &[Measurement],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut scenes: Vec<&str> = Vec::new();
    for m in ms {
        if !scenes.contains(&m.scene.as_str()) {
            scenes.push(&m.scene);
        }
    }
    // The figures are drawn for one scene: the paper's conference room when it was benchmarked.
    let focus = scenes.iter().copied().find(|s| *s == "conference").or(scenes.first().copied()).unwrap_or("");
    let packets: Vec<String> = settings.packets.iter().filter(|p| p.rays() > 1).map(|p| p.to_string()).collect();
    let fig_packet = packets.iter().find(|p| *p == "8x8").or(packets.last()).cloned().unwrap_or_default();

    let mut md = String::new();
    let _ = writeln!(md, "# raystream bench report\n");
    if settings.quick {
        let _ =
            writeln!(md, "**Quick smoke run (`--quick`): tiny images, one repetition; the numbers mean little.**\n");
    }
    let _ = writeln!(md, "- machine: {} ({} logical cores available)", machine.cpu, machine.cores);
    let _ = writeln!(md, "- commit: `{}`", machine.commit);
    let _ = writeln!(
        md,
        "- build: {} profile; target features compiled in: {}; RUSTFLAGS at build: {}",
        machine.profile,
        machine.target_features.join(", "),
        machine.rustflags.unwrap_or("(not visible to the crate)")
    );
    let _ = writeln!(
        md,
        "- settings: width {} (height keeps each scene's aspect), {} thread(s), {} timed repetition(s) per \
         configuration (medians; one more counted run per configuration for the work counters), packets {}, modes {}",
        settings.width,
        settings.threads,
        settings.reps,
        packets.join(", "),
        settings.modes.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(
        md,
        "- RCS: camera rays + shadow rays (`max_depth` 0). WRT: Whitted ray tracing to the scene's `max_depth`. \
         *single rays* = every ray traced alone (1x1). *single@P* = camera rays in PxP packets, secondary rays alone."
    );
    for n in notes {
        let _ = writeln!(md, "- note: {n}");
    }

    // Table 1.
    let _ = writeln!(md, "\n## Table 1: Mrays/s, single rays against packets, per packet size\n");
    let _ = writeln!(md, "Speedups are ratios within this run (same rays, same image).\n");
    for &mode in &settings.modes {
        for scene in &scenes {
            let single = find(ms, scene, mode, "single", "1x1").map(|m| m.mrays_per_s);
            let _ = writeln!(md, "### {scene}, {}\n", mode.name());
            let _ = writeln!(
                md,
                "| packet | single rays | single@P | runs | ray type | ray type / single rays | runs / single rays | ray type / runs |"
            );
            let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
            for p in &packets {
                let get = |pol: &str| find(ms, scene, mode, pol, p).map(|m| m.mrays_per_s);
                let (s1, ru, rt) = (get("single"), get("runs"), get("ray-type"));
                let r = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
                let _ = writeln!(
                    md,
                    "| {p} | {} | {} | {} | {} | {}x | {}x | {}x |",
                    fmt_opt(single, 3),
                    fmt_opt(s1, 3),
                    fmt_opt(ru, 3),
                    fmt_opt(rt, 3),
                    fmt_opt(r(rt, single), 2),
                    fmt_opt(r(ru, single), 2),
                    fmt_opt(r(rt, ru), 2)
                );
            }
            let _ = writeln!(md);
        }
    }

    // Table 2.
    let _ = writeln!(md, "## Table 2: RCS and WRT, Mrays/s per scene\n");
    let _ = writeln!(
        md,
        "Ray-type policy at {fig_packet}, and the best packet size; single rays for reference. Rays counted are all \
         rays traced (camera, shadow and secondary).\n"
    );
    let _ = writeln!(
        md,
        "| scene | image | mode | rays/frame | single rays | ray type {fig_packet} | best packet (ray type) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for scene in &scenes {
        for &mode in &settings.modes {
            let Some(base) = find(ms, scene, mode, "single", "1x1") else { continue };
            let at = find(ms, scene, mode, "ray-type", &fig_packet).map(|m| m.mrays_per_s);
            let best = ms
                .iter()
                .filter(|m| m.scene == *scene && m.mode == mode && m.policy == "ray-type")
                .max_by(|a, b| a.mrays_per_s.total_cmp(&b.mrays_per_s));
            let _ = writeln!(
                md,
                "| {scene} | {}x{} | {} | {} | {:.3} | {} | {} |",
                base.width,
                base.height,
                mode.name(),
                base.rays,
                base.mrays_per_s,
                fmt_opt(at, 3),
                best.map_or("–".into(), |b| format!("{:.3} ({})", b.mrays_per_s, b.packet))
            );
        }
    }

    let _ = writeln!(md, "\n## Table 3: DRT (distribution ray tracing)\n");
    let _ = writeln!(
        md,
        "Not available until distribution effects exist: raystream traces Whitted ray trees only (no area lights, \
         glossy sampling or depth of field yet), so the paper's Table 3 (DRT at 4/16/64 spp with one pixel's samples \
         per packet) cannot be measured.\n"
    );

    // Work counters.
    let _ = writeln!(md, "## Work per ray, every configuration\n");
    let _ = writeln!(
        md,
        "Box and primitive tests are per-ray tests (a packet's first-hit test counts once); *lanes* is the mean number \
         of rays a packet carries into a node it visits, *occupancy* that over the packet's size (1 for single rays). \
         *spread* = slowest / fastest timed repetition (noise). *count overhead* = median counted render time / \
         median uncounted time, pairs interleaved.\n"
    );
    let _ = writeln!(
        md,
        "| scene | mode | policy | packet | Mrays/s | spread | box/ray | prim/ray | rays/packet | lanes | occupancy | count overhead |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in ms {
        let t = m.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} | {:.3} | {:.3} |",
            m.scene,
            m.mode.name(),
            m.policy,
            m.packet,
            m.mrays_per_s,
            spread(&m.seconds),
            t.box_tests_per_ray(),
            t.prim_tests_per_ray(),
            t.rays_per_packet(),
            t.mean_active_lanes(),
            t.occupancy(),
            m.counted_seconds / m.median_seconds.max(1e-12)
        );
    }
    let overheads: Vec<f64> = ms.iter().map(|m| m.counted_seconds / m.median_seconds.max(1e-12)).collect();
    let _ = writeln!(md, "\nMedian counting overhead over all configurations: {:.3}x.\n", median(&overheads));

    for policy in ["ray-type", "runs"] {
        if let Some(m) = find(ms, focus, Mode::Wrt, policy, &fig_packet) {
            let _ = writeln!(md, "## Per depth and type: {focus}, WRT, {policy}, {fig_packet}\n");
            let _ = writeln!(md, "```text\n{}```\n", m.stats.table());
        }
    }

    let _ = writeln!(md, "## Figures ({focus}, WRT)\n");
    let _ = writeln!(md, "![Figure 6](fig6_tests_vs_packet.svg)\n");
    let _ = writeln!(md, "![Figure 8](fig8_tests_vs_depth.svg)\n");
    let _ = writeln!(md, "![Coherence](coherence.svg)\n");

    let mut written = Vec::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<()> {
        let p = dir.join(name);
        crate::output::write_atomic(&p, bytes)?;
        written.push(p);
        Ok(())
    };
    put("report.md", md.as_bytes())?;
    #[derive(Serialize)]
    struct Json<'a> {
        machine: &'a Machine,
        settings: &'a BenchSettings,
        notes: &'a [String],
        ray_types: [&'static str; RayType::COUNT],
        measurements: &'a [Measurement],
    }
    let json = serde_json::to_string_pretty(&Json {
        machine,
        settings,
        notes,
        ray_types: RayType::ALL.map(|k| k.name()),
        measurements: ms,
    })
    .map_err(|e| Error::invalid(dir.join("results.json"), e.to_string()))?;
    put("results.json", json.as_bytes())?;
    put("fig6_tests_vs_packet.svg", fig6(ms, focus, &packets).as_bytes())?;
    put("fig8_tests_vs_depth.svg", fig8(ms, focus, &fig_packet).as_bytes())?;
    put("coherence.svg", coherence(ms, focus, &fig_packet).as_bytes())?;
    Ok(written)
}

/// Figure 6: box and primitive tests per ray against packet size, one line per ray type (ray-type policy; the 1x1
/// point is the single-ray baseline).
fn fig6(ms: &[Measurement], scene: &str, packets: &[String]) -> String {
    let mut xs = vec!["1x1".to_string()];
    xs.extend(packets.iter().cloned());
    let at = |p: &str| {
        let policy = if p == "1x1" { "single" } else { "ray-type" };
        find(ms, scene, Mode::Wrt, policy, p).map(|m| m.stats.by_type())
    };
    let mut series = Vec::new();
    for (k, kind) in RayType::ALL.into_iter().enumerate() {
        let get = |f: fn(&BounceStats) -> f64| -> Vec<Option<f64>> {
            xs.iter().map(|p| at(p).map(|b| b[kind.index()]).filter(|b| b.rays > 0).map(|b| f(&b))).collect()
        };
        let boxes = get(BounceStats::box_tests_per_ray);
        if boxes.iter().all(Option::is_none) {
            continue;
        }
        series.push(Series { name: format!("{} box", kind.name()), values: boxes, color: PALETTE[k], dashed: false });
        series.push(Series {
            name: format!("{} prim", kind.name()),
            values: get(BounceStats::prim_tests_per_ray),
            color: PALETTE[k],
            dashed: true,
        });
    }
    line_chart(
        &format!("Fig. 6: tests per ray vs packet size ({scene}, WRT, ray type)"),
        "packet size",
        "tests per ray, log scale (solid: box, dashed: primitive)",
        &xs,
        &series,
        Scale::Log,
    )
}

fn depth_axis(ms: &[Measurement], scene: &str, packet: &str) -> Vec<String> {
    let deepest = ms
        .iter()
        .filter(|m| m.scene == scene && m.mode == Mode::Wrt && m.packet == packet)
        .filter_map(|m| m.stats.max_depth_reached())
        .max()
        .unwrap_or(0);
    // Past a dozen bounces the rays are few and the curves mere noise.
    (0..=deepest.min(12)).map(|d| d.to_string()).collect()
}

/// Figure 8: box and primitive tests per ray against bounce depth, ray-type policy against runs.
fn fig8(ms: &[Measurement], scene: &str, packet: &str) -> String {
    let xs = depth_axis(ms, scene, packet);
    let mut series = Vec::new();
    for (k, policy) in ["ray-type", "runs"].into_iter().enumerate() {
        let Some(m) = find(ms, scene, Mode::Wrt, policy, packet) else { continue };
        let depths = m.stats.by_depth();
        let get = |f: fn(&BounceStats) -> f64| -> Vec<Option<f64>> {
            (0..xs.len()).map(|d| depths.get(d).filter(|b| b.rays > 0).map(f)).collect()
        };
        series.push(Series {
            name: format!("{policy} box"),
            values: get(BounceStats::box_tests_per_ray),
            color: PALETTE[k],
            dashed: false,
        });
        series.push(Series {
            name: format!("{policy} prim"),
            values: get(BounceStats::prim_tests_per_ray),
            color: PALETTE[k],
            dashed: true,
        });
    }
    line_chart(
        &format!("Fig. 8: tests per ray vs depth ({scene}, WRT, {packet})"),
        "bounce depth",
        "tests per ray, log scale (solid: box, dashed: primitive)",
        &xs,
        &series,
        Scale::Log,
    )
}

/// Mean rays a packet carries into each node it visits, by depth and ray type, ray-type policy (solid) against
/// runs (dashed).
fn coherence(ms: &[Measurement], scene: &str, packet: &str) -> String {
    let xs = depth_axis(ms, scene, packet);
    let mut series = Vec::new();
    for (dashed, policy) in [(false, "ray-type"), (true, "runs")] {
        let Some(m) = find(ms, scene, Mode::Wrt, policy, packet) else { continue };
        for (k, kind) in RayType::ALL.into_iter().enumerate() {
            let values: Vec<Option<f64>> = (0..xs.len())
                .map(|d| {
                    m.stats
                        .bounces
                        .get(d)
                        .map(|l| l[kind.index()])
                        .filter(|b| b.rays > 0)
                        .map(|b| b.mean_active_lanes())
                })
                .collect();
            if values.iter().any(Option::is_some) {
                series.push(Series { name: format!("{policy} {}", kind.name()), values, color: PALETTE[k], dashed });
            }
        }
    }
    line_chart(
        &format!("Coherence: rays carried per packet node visit ({scene}, WRT, {packet})"),
        "bounce depth",
        "mean active lanes per node visit",
        &xs,
        &series,
        Scale::Linear,
    )
}
