//! The `raystream bench` report: Markdown tables in the shape of Boulos et al. 2007's, the raw results as JSON, and
//! the SVG figures, from the library's [`raystream::bench`] measurements.

use std::fmt::Write as _;

use serde::Serialize;

use raystream::bench::{BenchSettings, DrtResults, DrtSettings, Knob, Measurement, Mode, SweepPoint};
use raystream::stats::{median, BounceStats};
use raystream::stream::RayType;

use super::machine::Machine;
use super::svg::{Chart, Series, XAxis, PALETTE};

/// Slowest over fastest repetition: the timing noise of one configuration.
fn spread(v: &[f64]) -> f64 {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    if lo > 0.0 {
        hi / lo
    } else {
        1.0
    }
}

fn find<'a>(ms: &'a [Measurement], scene: &str, mode: Mode, policy: &str, packet: &str) -> Option<&'a Measurement> {
    ms.iter().find(|m| m.scene == scene && m.mode == mode && m.policy == policy && m.packet == packet)
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

/// A report's title and its lines on the run: whether it was a quick one, the machine, commit and build.
fn header(title: &str, quick: bool, machine: &Machine) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# {title}\n");
    if quick {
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
    md
}

/// The kernels the measurements ran, each with the packet sizes it ran at: `wide/avx512 (1x1); hybrid/avx512
/// (2x2, 4x4)`.
fn kernels_line(ms: &[Measurement]) -> String {
    let mut kernels: Vec<(&str, Vec<&str>)> = Vec::new();
    for m in ms {
        match kernels.iter_mut().find(|(k, _)| *k == m.kernel) {
            Some((_, packets)) if !packets.contains(&m.packet.as_str()) => packets.push(&m.packet),
            Some(_) => {}
            None => kernels.push((&m.kernel, vec![&m.packet])),
        }
    }
    let parts: Vec<String> = kernels.iter().map(|(k, p)| format!("{k} ({})", p.join(", "))).collect();
    parts.join("; ")
}

/// The files a report consists of.
pub const REPORT_FILES: [&str; 5] =
    ["report.md", "results.json", "fig6_tests_vs_packet.svg", "fig8_tests_vs_depth.svg", "coherence.svg"];

/// The report's files, named as in [`REPORT_FILES`] and in that order: `report.md`, `results.json` and the SVG
/// figures. `notes` are printed near the top (skipped scenes, for instance).
pub fn report(
    machine: &Machine,
    settings: &BenchSettings,
    notes: &[String],
    ms: &[Measurement],
) -> Vec<(&'static str, Vec<u8>)> {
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

    let mut md = header("raystream bench report", settings.quick, machine);
    let _ = writeln!(
        md,
        "- settings: width {} (height keeps each scene's aspect), {} thread(s), {} timed repetition(s) per \
         configuration (medians; one more counted run per configuration for the work counters), packets {}, modes \
         {}, BVH quality {}, {} clock",
        settings.width,
        settings.threads,
        settings.reps,
        packets.join(", "),
        settings.modes.iter().map(|m| m.name()).collect::<Vec<_>>().join(", "),
        settings.bvh_quality,
        settings.clock.name()
    );
    let _ = writeln!(md, "- kernels: {}", kernels_line(ms));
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
        "Measured by `raystream bench --drt` (its own report, `drt-report.md`): the paper's Table 3 at 4, 16 and 64 \
         spp with one pixel's samples per packet, the DRT column of Table 2 and Figure 7.\n"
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
        "| scene | mode | policy | packet | rays | Mrays/s | spread | box/ray | prim/ray | rays/packet | lanes | occupancy | count overhead |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in ms {
        let t = m.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.3} | {:.2} | {:.2} | {:.2} | {:.1} | {:.2} | {:.3} | {:.3} |",
            m.scene,
            m.mode.name(),
            m.policy,
            m.packet,
            m.rays,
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
    if let Some(overhead) = median(&overheads) {
        let _ = writeln!(md, "\nMedian counting overhead over all configurations: {overhead:.3}x.\n");
    }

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

    #[derive(Serialize)]
    struct Json<'a> {
        machine: &'a Machine,
        settings: &'a BenchSettings,
        notes: &'a [String],
        measurements: &'a [Measurement],
    }
    // Plain data (strings, numbers, vectors): serialising it cannot fail.
    let json = serde_json::to_string_pretty(&Json { machine, settings, notes, measurements: ms })
        .expect("the report serialises");
    vec![
        ("report.md", md.into_bytes()),
        ("results.json", json.into_bytes()),
        ("fig6_tests_vs_packet.svg", fig6(ms, focus, &packets).into_bytes()),
        ("fig8_tests_vs_depth.svg", fig8(ms, focus, &fig_packet).into_bytes()),
        ("coherence.svg", coherence(ms, focus, &fig_packet).into_bytes()),
    ]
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
        series.push(Series::categorical(format!("{} box", kind.name()), &boxes, PALETTE[k], false));
        let prims = get(BounceStats::prim_tests_per_ray);
        series.push(Series::categorical(format!("{} prim", kind.name()), &prims, PALETTE[k], true));
    }
    Chart {
        title: format!("Fig. 6: tests per ray vs packet size ({scene}, WRT, ray type)"),
        x_label: "packet size".into(),
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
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
        let boxes = get(BounceStats::box_tests_per_ray);
        series.push(Series::categorical(format!("{policy} box"), &boxes, PALETTE[k], false));
        let prims = get(BounceStats::prim_tests_per_ray);
        series.push(Series::categorical(format!("{policy} prim"), &prims, PALETTE[k], true));
    }
    Chart {
        title: format!("Fig. 8: tests per ray vs depth ({scene}, WRT, {packet})"),
        x_label: "bounce depth".into(),
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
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
                series.push(Series::categorical(format!("{policy} {}", kind.name()), &values, PALETTE[k], dashed));
            }
        }
    }
    Chart {
        title: format!("Coherence: rays carried per packet node visit ({scene}, WRT, {packet})"),
        x_label: "bounce depth".into(),
        y_label: "mean active lanes per node visit".into(),
        x_axis: XAxis::Categories(xs),
        series,
        ring_legend: None,
    }
    .render()
}

// ---------------------------------------------------------------------------------------------------------------
// The DRT report (`raystream bench --drt`).

/// The files a DRT report consists of.
pub const DRT_REPORT_FILES: [&str; 5] =
    ["drt-report.md", "drt-results.json", "fig7_aperture.svg", "fig7_light_size.svg", "fig7_glossy_exponent.svg"];

/// The paper's Table 2 (M rays/s, one 2.4 GHz Opteron core): RCS, WRT, DRT.
const PAPER_TABLE2: [(&str, [f64; 3]); 3] =
    [("conference", [3.25, 1.79, 0.88]), ("rtrt", [3.30, 2.00, 1.53]), ("poolhall", [2.83, 0.83, 1.23])];

/// The paper's Table 3 (conference room, DRT, M rays/s): packet, single ray, ray type.
const PAPER_TABLE3: [(&str, f64, f64); 3] = [("2x2", 0.42, 0.73), ("4x4", 0.44, 0.88), ("8x8", 0.29, 0.88)];

fn find_drt<'a>(
    ms: &'a [Measurement],
    scene: &str,
    mode: Mode,
    variant: &str,
    policy: &str,
    layout: Option<&str>,
) -> Option<&'a Measurement> {
    ms.iter().find(|m| {
        m.scene == scene
            && m.mode == mode
            && m.variant == variant
            && m.policy == policy
            && layout.is_none_or(|l| m.layout == l || m.packet == "1x1")
    })
}

/// The DRT report's files, named as in [`DRT_REPORT_FILES`] and in that order.
pub fn drt_report(
    machine: &Machine,
    settings: &DrtSettings,
    notes: &[String],
    r: &DrtResults,
) -> Vec<(&'static str, Vec<u8>)> {
    let ms = &r.measurements;
    let mut scenes: Vec<&str> = Vec::new();
    for m in ms.iter().filter(|m| m.variant.is_empty()) {
        if !scenes.contains(&m.scene.as_str()) {
            scenes.push(&m.scene);
        }
    }
    let mut md = header("raystream bench --drt report", settings.quick, machine);
    let _ = writeln!(
        md,
        "- settings: width {} (height keeps each scene's aspect), {} thread(s), {} timed repetition(s) per \
         configuration (medians, interleaved; one counted render after each for the work counters); DRT at {} spp \
         traced as packets of one pixel's samples; packet {}; Figure 7 at width {}, {} spp; {} clock",
        settings.width,
        settings.threads,
        settings.reps,
        settings.spp,
        settings.packet,
        settings.sweep_width,
        settings.sweep_spp,
        settings.clock.name()
    );
    let _ = writeln!(md, "- kernels: {}; Figure 7's counted renders: {}", kernels_line(ms), settings.kernels.packets);
    let samplers: Vec<String> = r.samplers.iter().map(|(scene, name)| format!("{scene} `{name}`")).collect();
    let _ = writeln!(
        md,
        "- sampler: {} ({})",
        settings.sampler.map_or("each scene's own".to_string(), |k| format!("`--sampler {k}`")),
        samplers.join(", ")
    );
    let _ = writeln!(
        md,
        "- RCS and WRT render the scene's Whitted version (`raystream::bench::whitted_version`: pinhole, 1 spp, each \
         area light a point light, glossy as Phong with a mirror ray, rough glass smooth); DRT renders the scene \
         itself. Mrays/s counts every ray traced (camera, shadow, reflection, refraction, glossy) over the render's \
         time on the clock named above."
    );
    for n in notes {
        let _ = writeln!(md, "- note: {n}");
    }
    for (scene, plan) in &r.plans {
        // The plan prints as lines; one list item holds them joined.
        let plan: Vec<&str> = plan.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let _ = writeln!(md, "- plan of {scene}: {}", plan.join("; "));
    }

    let _ = writeln!(md, "\n## Table 2: RCS, WRT and DRT, Mrays/s per scene\n");
    let _ = writeln!(
        md,
        "Ray-type policy ({} packets; DRT: one pixel's {} samples per packet), single rays in brackets; the paper's \
         figures (one 2.4 GHz Opteron 880 core, 2007) on the right.\n",
        settings.packet, settings.spp
    );
    let _ = writeln!(
        md,
        "| scene | RCS | WRT | DRT | DRT / WRT | rays per frame (RCS / WRT / DRT) | paper RCS | paper WRT | paper DRT | paper DRT / WRT |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for scene in &scenes {
        let get = |mode, policy| {
            find_drt(ms, scene, mode, "", policy, Some(if mode == Mode::Drt { "samples" } else { "pixels" }))
        };
        let cell = |mode| {
            let rt = get(mode, "ray-type").map(|m| m.mrays_per_s);
            let s = get(mode, "single").map(|m| m.mrays_per_s);
            format!("{} ({})", fmt_opt(rt, 3), fmt_opt(s, 3))
        };
        let ratio =
            get(Mode::Drt, "ray-type").zip(get(Mode::Wrt, "ray-type")).map(|(d, w)| d.mrays_per_s / w.mrays_per_s);
        let rays: Vec<String> = [Mode::Rcs, Mode::Wrt, Mode::Drt]
            .iter()
            .map(|&m| get(m, "single").map_or("–".into(), |m| m.rays.to_string()))
            .collect();
        let paper = PAPER_TABLE2.iter().find(|(n, _)| scene.starts_with(n)).map(|(_, v)| *v);
        let p = |i: usize| paper.map_or("–".into(), |v| format!("{:.2}", v[i]));
        let _ = writeln!(
            md,
            "| {scene} | {} | {} | {} | {}x | {} | {} | {} | {} | {} |",
            cell(Mode::Rcs),
            cell(Mode::Wrt),
            cell(Mode::Drt),
            fmt_opt(ratio, 2),
            rays.join(" / "),
            p(0),
            p(1),
            p(2),
            paper.map_or("–".into(), |v| format!("{:.2}x", v[2] / v[1]))
        );
    }

    let _ = writeln!(md, "\n## How much coherence blur costs\n");
    let _ = writeln!(
        md,
        "The paper's question: does distribution ray tracing destroy the coherence packets need? Per scene, the \
         speed-up of ray-type packets over single rays in WRT and in DRT (same machine, same run), and the lanes a \
         packet carries into each node it visits (of {} for WRT pixel packets and DRT sample packets alike).\n",
        settings.packet.rays()
    );
    let _ = writeln!(
        md,
        "| scene | WRT speed-up | DRT speed-up | DRT / WRT speed-up | WRT lanes per visit | DRT lanes per visit | \
         WRT box/ray | DRT box/ray |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for scene in &scenes {
        let get = |mode, policy| {
            find_drt(ms, scene, mode, "", policy, Some(if mode == Mode::Drt { "samples" } else { "pixels" }))
        };
        let speedup = |mode| get(mode, "ray-type").zip(get(mode, "single")).map(|(r, s)| r.mrays_per_s / s.mrays_per_s);
        let (w, d) = (speedup(Mode::Wrt), speedup(Mode::Drt));
        let total = |mode| get(mode, "ray-type").map(|m| m.stats.total());
        let (tw, td) = (total(Mode::Wrt), total(Mode::Drt));
        let _ = writeln!(
            md,
            "| {scene} | {}x | {}x | {} | {} | {} | {} | {} |",
            fmt_opt(w, 2),
            fmt_opt(d, 2),
            fmt_opt(d.zip(w).map(|(d, w)| d / w), 2),
            fmt_opt(tw.map(|t| t.mean_active_lanes()), 2),
            fmt_opt(td.map(|t| t.mean_active_lanes()), 2),
            fmt_opt(tw.map(|t| t.box_tests_per_ray()), 1),
            fmt_opt(td.map(|t| t.box_tests_per_ray()), 1)
        );
    }

    let paper_rows: Vec<&Measurement> = ms.iter().filter(|m| m.variant == "paper").collect();
    if !paper_rows.is_empty() {
        let _ = writeln!(md, "\n## The conference room at the paper's settings (depth 5, no ray-tree attenuation)\n");
        let _ = writeln!(md, "| mode | policy | packet | layout | spp | rays | Mrays/s | box/ray | prim/ray |");
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        for m in paper_rows {
            let t = m.stats.total();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {:.3} | {:.1} | {:.1} |",
                m.mode.name(),
                m.policy,
                m.packet,
                m.layout,
                m.spp,
                m.rays,
                m.mrays_per_s,
                t.box_tests_per_ray(),
                t.prim_tests_per_ray()
            );
        }
    }

    let _ = writeln!(md, "\n## Packets under distribution: one pixel's samples against a block of pixels\n");
    let _ = writeln!(
        md,
        "DRT, ray type, {} packets: *samples* = the {} samples of one pixel per camera packet; *pixels* = a block of \
         pixels at one sample each, one pass per sample index.\n",
        settings.packet, settings.spp
    );
    let _ = writeln!(md, "| scene | layout | Mrays/s | box/ray | prim/ray | lanes per node visit |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for scene in &scenes {
        for layout in ["samples", "pixels"] {
            if let Some(m) = ms.iter().find(|m| {
                m.scene == *scene
                    && m.mode == Mode::Drt
                    && m.variant.is_empty()
                    && m.policy == "ray-type"
                    && m.layout == layout
            }) {
                let t = m.stats.total();
                let _ = writeln!(
                    md,
                    "| {scene} | {layout} | {:.3} | {:.1} | {:.1} | {:.2} |",
                    m.mrays_per_s,
                    t.box_tests_per_ray(),
                    t.prim_tests_per_ray(),
                    t.mean_active_lanes()
                );
            }
        }
    }

    let t3: Vec<&Measurement> = ms.iter().filter(|m| m.variant == "table3").collect();
    if let Some(first) = t3.first() {
        let _ = writeln!(md, "\n## Table 3: DRT on {}, one pixel per packet, Mrays/s\n", first.scene);
        let _ = writeln!(
            md,
            "| packet | spp | single rays | runs | ray type | ray type / single | paper single | paper ray type | paper speedup |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        let mut spps: Vec<u32> = t3.iter().map(|m| m.spp).collect();
        spps.dedup();
        for spp in spps {
            let get = |policy: &str| t3.iter().find(|m| m.spp == spp && m.policy == policy).map(|m| m.mrays_per_s);
            let packet =
                t3.iter().find(|m| m.spp == spp && m.policy == "ray-type").map_or("–".into(), |m| m.packet.clone());
            let (s, ru, rt) = (get("single"), get("runs"), get("ray-type"));
            let paper = PAPER_TABLE3.iter().find(|(p, _, _)| *p == packet);
            let _ = writeln!(
                md,
                "| {packet} | {spp} | {} | {} | {} | {}x | {} | {} | {} |",
                fmt_opt(s, 3),
                fmt_opt(ru, 3),
                fmt_opt(rt, 3),
                fmt_opt(rt.zip(s).map(|(a, b)| a / b), 2),
                paper.map_or("–".into(), |p| format!("{:.2}", p.1)),
                paper.map_or("–".into(), |p| format!("{:.2}", p.2)),
                paper.map_or("–".into(), |p| format!("{:.2}x", p.2 / p.1))
            );
        }
    }

    let _ = writeln!(md, "\n## Work per ray type, DRT (ray type, one pixel's samples per packet)\n");
    let _ = writeln!(md, "| scene | ray type | rays | box/ray | prim/ray | rays/packet | lanes | occupancy |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for scene in &scenes {
        let Some(m) = find_drt(ms, scene, Mode::Drt, "", "ray-type", Some("samples")) else { continue };
        let by = m.stats.by_type();
        for kind in RayType::ALL {
            let b = by[kind.index()];
            if b.rays == 0 {
                continue;
            }
            let _ = writeln!(
                md,
                "| {scene} | {} | {} | {:.1} | {:.1} | {:.1} | {:.2} | {:.3} |",
                kind.name(),
                b.rays,
                b.box_tests_per_ray(),
                b.prim_tests_per_ray(),
                b.rays_per_packet(),
                b.mean_active_lanes(),
                b.occupancy()
            );
        }
    }

    let _ = writeln!(md, "\n## Every configuration\n");
    let _ = writeln!(
        md,
        "| scene | mode | variant | spp | policy | packet | layout | rays | Mrays/s | spread | box/ray | prim/ray |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for m in ms {
        let t = m.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.2} | {:.1} | {:.1} |",
            m.scene,
            m.mode.name(),
            if m.variant.is_empty() { "–" } else { &m.variant },
            m.spp,
            m.policy,
            m.packet,
            m.layout,
            m.rays,
            m.mrays_per_s,
            spread(&m.seconds),
            t.box_tests_per_ray(),
            t.prim_tests_per_ray()
        );
    }

    let _ = writeln!(md, "\n## Figure 7: tests per ray against the blur\n");
    let _ = writeln!(md, "| knob | value | policy | box/ray | prim/ray | rays |");
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for p in &r.sweeps {
        let t = p.stats.total();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} | {:.2} | {} |",
            p.knob.name(),
            p.value,
            p.policy,
            t.box_tests_per_ray(),
            t.prim_tests_per_ray(),
            t.rays
        );
    }
    let _ = writeln!(md, "\n![aperture](fig7_aperture.svg)\n\n![light size](fig7_light_size.svg)\n");
    let _ = writeln!(md, "![glossy exponent](fig7_glossy_exponent.svg)\n");

    #[derive(Serialize)]
    struct Json<'a> {
        machine: &'a Machine,
        settings: &'a DrtSettings,
        notes: &'a [String],
        results: &'a DrtResults,
    }
    // Plain data (strings, numbers, vectors): serialising it cannot fail.
    let json =
        serde_json::to_string_pretty(&Json { machine, settings, notes, results: r }).expect("the report serialises");
    let fig = |knob| fig7(&r.sweeps, knob).into_bytes();
    vec![
        ("drt-report.md", md.into_bytes()),
        ("drt-results.json", json.into_bytes()),
        ("fig7_aperture.svg", fig(Knob::Aperture)),
        ("fig7_light_size.svg", fig(Knob::LightSize)),
        ("fig7_glossy_exponent.svg", fig(Knob::GlossyExponent)),
    ]
}

/// Figure 7: box and primitive tests per ray (all rays) against one knob, ray type against runs.
fn fig7(sweeps: &[SweepPoint], knob: Knob) -> String {
    let points: Vec<&SweepPoint> = sweeps.iter().filter(|p| p.knob == knob).collect();
    let mut values: Vec<f32> = Vec::new();
    for p in &points {
        if !values.contains(&p.value) {
            values.push(p.value);
        }
    }
    let label = |v: f32| match knob {
        Knob::GlossyExponent => format!("{v}"),
        _ => format!("{v}x"),
    };
    let mut series = Vec::new();
    for (k, policy) in ["ray-type", "runs"].into_iter().enumerate() {
        let get = |f: fn(&BounceStats) -> f64| -> Vec<Option<f64>> {
            values
                .iter()
                .map(|v| points.iter().find(|p| p.value == *v && p.policy == policy).map(|p| f(&p.stats.total())))
                .collect()
        };
        series.push(Series::categorical(
            format!("{policy} box"),
            &get(BounceStats::box_tests_per_ray),
            PALETTE[k],
            false,
        ));
        series.push(Series::categorical(
            format!("{policy} prim"),
            &get(BounceStats::prim_tests_per_ray),
            PALETTE[k],
            true,
        ));
    }
    let scene = points.first().map_or("", |p| p.scene.as_str());
    Chart {
        title: format!("Fig. 7: tests per ray vs {} ({scene}, DRT)", knob.name()),
        x_label: match knob {
            Knob::Aperture => "aperture (multiple of the scene's)".into(),
            Knob::LightSize => "area light size (multiple of the scene's)".into(),
            Knob::GlossyExponent => "Phong exponent of every glossy material".into(),
        },
        y_label: "tests per ray (solid: box, dashed: primitive)".into(),
        x_axis: XAxis::Categories(values.iter().map(|&v| label(v)).collect()),
        series,
        ring_legend: None,
    }
    .render()
}
