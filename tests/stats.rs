//! Per-bounce statistics: the library's `Stats`, the `--stats` JSON (a flat list of records naming depth and ray
//! type) and the summary table agree; the counters are identical whatever the thread count; counting never changes
//! the image. `bench --quick` writes a report whose tables have a row per configuration with consistent numbers and
//! whose figures have the expected series; bad bench arguments are refused before any work.

mod report;

use std::path::Path;
use std::process::Command;

use raystream::bench::{self, BenchClock, BenchKernels, BenchScene, BenchSettings, Mode};
use raystream::bvh::BuildQuality;
use report::{markdown_table, svg_series};

use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::stats::StatsFile;
use raystream::stream::RayType;
use raystream::traverse::Kernel;

fn small_scene() -> raystream::scene::Scene {
    let mut scene = raystream::scene::default_scene();
    scene.image.width = 48;
    scene.image.height = 36;
    scene
}

/// The paper's packet tracer: the packet counters are what these tests check.
fn options(packet: u32, threads: usize, count_work: bool) -> RenderOptions {
    let packet = PacketShape::new(packet, packet).unwrap();
    RenderOptions { packet, threads, count_work, kernel: Kernel::Packet, ..RenderOptions::default() }
}

#[test]
fn counters_are_identical_across_threads_and_counting_keeps_the_image() {
    let renderer = Renderer::new(&small_scene()).unwrap();
    for policy in Policy::ALL {
        for packet in [1, 4, 8] {
            let one = renderer.render(&policy, &options(packet, 1, true)).unwrap();
            let two = renderer.render(&policy, &options(packet, 2, true)).unwrap();
            assert_eq!(one.stats.counters(), two.stats.counters(), "{policy:?} {packet}");
            assert!(one.stats.work_counted);
            let t = one.stats.total();
            assert!(t.box_tests > 0 && t.prim_tests > 0, "{policy:?} {packet}: {t:?}");
            if packet > 1 {
                assert!(t.packet_nodes > 0 && t.active_lanes <= t.lane_slots && t.active_lanes >= t.packet_nodes);
            }
            let plain = renderer.render(&policy, &options(packet, 2, false)).unwrap();
            assert_eq!(plain.image.rgb, one.image.rgb, "counting changed the image");
            assert!(!plain.stats.work_counted);
            // Rays, hits and packets are counted either way, and the same.
            for (a, b) in plain.stats.rows().zip(one.stats.rows()) {
                assert_eq!((a.0, a.1, a.2.rays, a.2.hits, a.2.packets), (b.0, b.1, b.2.rays, b.2.hits, b.2.packets));
            }
            assert_eq!(plain.stats.total().box_tests, 0);
        }
    }
}

#[test]
fn the_wide_kernel_counts_every_child_box_and_no_packet_visits() {
    let renderer = Renderer::new(&small_scene()).unwrap();
    for policy in Policy::ALL {
        let wide = |threads| RenderOptions { kernel: Kernel::Wide, ..options(4, threads, true) };
        let one = renderer.render(&policy, &wide(1)).unwrap();
        let two = renderer.render(&policy, &wide(2)).unwrap();
        assert_eq!(one.stats.counters(), two.stats.counters(), "{policy:?}");
        let packets = renderer.render(&policy, &options(4, 1, true)).unwrap();
        assert_eq!(one.image.rgb, packets.image.rgb, "{policy:?}: the kernel changed the image");
        let (w, p) = (one.stats.total(), packets.stats.total());
        assert_eq!((w.rays, w.hits, w.packets), (p.rays, p.hits, p.packets), "{policy:?}");
        // Single rays: no packet visits; a box test per child box of every node visited, so at least one per ray
        // (the root's children) and a triangle test per triangle of every leaf visited.
        assert_eq!((w.packet_nodes, w.active_lanes, w.lane_slots), (0, 0, 0), "{policy:?}");
        assert!(w.box_tests >= 2 * w.rays && w.prim_tests > 0, "{policy:?}: {w:?}");
    }
}

#[test]
fn library_json_and_table_agree() {
    let dir = std::env::temp_dir().join(format!("raystream-stats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("stats.json");
    let image = dir.join("out.png");
    let out = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["render", "--width", "48", "--height", "36", "--packet", "4x4", "--policy", "runs", "--threads", "2"])
        .args(["-o".as_ref(), image.as_os_str(), "--stats".as_ref(), json.as_os_str()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let file = StatsFile::read(&json).unwrap();
    assert_eq!(file.ray_types, RayType::ALL.map(|k| k.name()).to_vec());
    // Written again, it reads back the same.
    let again = dir.join("again.json");
    file.write(&again).unwrap();
    assert_eq!(StatsFile::read(&again).unwrap(), file);
    assert_eq!((file.policy.as_str(), file.packet.as_str(), file.width, file.height), ("runs", "4x4", 48, 36));

    // The command line's default kernel, resolved (`auto` is the hybrid for runs in 4x4 packets), and the SIMD
    // path it ran on.
    assert_eq!(file.kernel, "hybrid");
    assert!(file.isa.parse::<raystream::simd::Isa>().is_ok_and(|i| i.is_supported()), "{}", file.isa);
    let auto = RenderOptions { kernel: Kernel::Auto, ..options(4, 1, true) };
    let lib = Renderer::new(&small_scene()).unwrap().render(&Policy::Runs, &auto).unwrap();
    assert_eq!(file.stats.counters(), lib.stats.counters(), "JSON and library disagree");

    // The raw JSON, as jq or pandas sees it: one record per depth and ray type, naming both, no index arithmetic.
    let raw: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let records = raw["stats"]["records"].as_array().expect("stats.records is a list");
    assert_eq!(records.len(), lib.stats.bounces.len() * RayType::COUNT);
    for (depth, kind, b) in lib.stats.rows() {
        let r = records
            .iter()
            .find(|r| r["depth"] == depth && r["ray_type"] == kind.name())
            .unwrap_or_else(|| panic!("no record for depth {depth} {}", kind.name()));
        assert_eq!(r["rays"], b.rays);
        assert_eq!(r["hits"], b.hits);
        assert_eq!(r["packets"], b.packets);
        assert_eq!(r["box_tests"], b.box_tests);
        assert_eq!(r["prim_tests"], b.prim_tests);
    }
    let rays: u64 = records.iter().map(|r| r["rays"].as_u64().unwrap()).sum();
    assert_eq!(rays, lib.stats.total_rays());

    // The table printed in the summary is `Stats::table` of the same struct: every row's rays and hits appear in it.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&file.stats.table().lines().next().unwrap().to_string()), "{stdout}");
    for (depth, kind, b) in lib.stats.rows() {
        let line = stdout
            .lines()
            .find(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                f.len() > 4 && f[0] == depth.to_string() && f[1] == kind.name()
            })
            .unwrap_or_else(|| panic!("no row for depth {depth} {}: {stdout}", kind.name()));
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f[2..5], [b.rays.to_string(), b.hits.to_string(), b.packets.to_string()]);
        assert_eq!(f[5], format!("{:.2}", b.box_tests_per_ray()));
        assert_eq!(f[6], format!("{:.2}", b.prim_tests_per_ray()));
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn raystream(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_raystream")).args(args).output().expect("the binary runs")
}

fn temp_dir(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("raystream-bench-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&dir);
    dir
}

/// The configurations of one scene and mode as the report names them: the single-ray baseline, then each policy
/// at each packet size.
fn expected_configs() -> Vec<(String, String)> {
    let mut c = vec![("single".to_string(), "1x1".to_string())];
    for p in ["2x2", "4x4", "8x8", "16x16"] {
        for policy in ["single", "runs", "ray-type"] {
            c.push((policy.to_string(), p.to_string()));
        }
    }
    c
}

#[test]
fn bench_quick_writes_tables_and_figures_that_hold_together() {
    let dir = temp_dir("quick");
    let out = raystream(&["bench", "--quick", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    for name in ["report.md", "results.json", "fig6_tests_vs_packet.svg", "fig8_tests_vs_depth.svg", "coherence.svg"] {
        let line = format!("wrote {}", dir.join(name).display());
        assert!(stdout.lines().any(|l| l == line), "{line:?} not in {stdout}");
    }

    // What the quick run renders, from the library: the embedded scene at 32 pixels wide, RCS and WRT.
    let mut scene = raystream::scene::default_scene();
    let height = (32.0 * scene.image.height as f64 / scene.image.width as f64).round() as u32;
    (scene.image.width, scene.image.height) = (32, height);
    let wrt = Renderer::new(&scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap().stats;
    scene.tree.max_depth = 0;
    let rcs = Renderer::new(&scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap().stats;

    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("Quick smoke run") && md.contains("- commit: `") && md.contains("Table 3"));
    // The work table: one row per mode and configuration, in order, every number parsing, and the same rays for
    // every policy and packet size (the same image, so the same ray set), equal to the library's count.
    let (header, rows) = markdown_table(&md, "## Work per ray, every configuration");
    assert_eq!(
        header,
        [
            "scene",
            "mode",
            "policy",
            "packet",
            "rays",
            "Mrays/s",
            "spread",
            "box/ray",
            "prim/ray",
            "rays/packet",
            "lanes",
            "occupancy",
            "count overhead"
        ]
    );
    let mut expected = Vec::new();
    for mode in ["RCS", "WRT"] {
        for (policy, packet) in expected_configs() {
            expected.push(vec!["default".to_string(), mode.to_string(), policy, packet]);
        }
    }
    assert_eq!(rows.iter().map(|r| r[..4].to_vec()).collect::<Vec<_>>(), expected);
    for r in &rows {
        let num = |c: usize| -> f64 { r[c].parse().unwrap_or_else(|_| panic!("{:?} in {r:?}", r[c])) };
        let rays: u64 = r[4].parse().unwrap();
        assert_eq!(rays, if r[1] == "RCS" { rcs.total_rays() } else { wrt.total_rays() }, "{r:?}");
        assert!(num(5) > 0.0 && num(6) >= 1.0, "{r:?}");
        assert!(num(7) > 0.0 && num(8) > 0.0, "{r:?}");
        let packet: f64 = r[3].split('x').map(|n| n.parse::<f64>().unwrap()).product();
        let (per_packet, lanes, occupancy) = (num(9), num(10), num(11));
        assert!(per_packet >= 1.0 && per_packet <= packet, "{r:?}");
        assert!(lanes >= 1.0 && lanes <= packet && occupancy > 0.0 && occupancy <= 1.0, "{r:?}");
        if r[3] == "1x1" {
            assert_eq!((per_packet, lanes, occupancy), (1.0, 1.0, 1.0), "{r:?}");
        }
        assert!(num(12) > 0.0, "{r:?}");
    }
    assert!(rcs.total_rays() < wrt.total_rays());
    // Table 1, per mode: a row per packet size; the speed-up columns are the ratios of the speed columns.
    for mode in ["RCS", "WRT"] {
        let (_, t1) = markdown_table(&md, &format!("### default, {mode}"));
        assert_eq!(t1.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(), ["2x2", "4x4", "8x8", "16x16"]);
        for r in &t1 {
            let v: Vec<f64> = r[1..].iter().map(|c| c.trim_end_matches('x').parse().unwrap()).collect();
            // The speeds are printed to 3 decimals and the ratios to 2, and both are rounded: a ratio of printed
            // speeds may differ from the printed ratio by the ratio's own rounding plus what the speeds' rounding
            // does to their quotient, which is large when a loaded machine makes the speeds small.
            let agrees = |ratio: f64, num: f64, den: f64| {
                let q = num / den;
                (ratio - q).abs() <= 0.005 + 1.01 * q * (0.0005 / num + 0.0005 / den) + 1e-9
            };
            assert!(agrees(v[4], v[3], v[0]), "ray type / single rays: {r:?}");
            assert!(agrees(v[5], v[2], v[0]), "runs / single rays: {r:?}");
            assert!(agrees(v[6], v[3], v[2]), "ray type / runs: {r:?}");
        }
    }
    let (_, t2) = markdown_table(&md, "## Table 2");
    assert_eq!(
        t2.iter().map(|r| (r[0].as_str(), r[2].as_str())).collect::<Vec<_>>(),
        [("default", "RCS"), ("default", "WRT")]
    );
    assert_eq!(t2[0][3], rcs.total_rays().to_string());
    assert_eq!(t2[1][3], wrt.total_rays().to_string());

    // results.json: every measurement, with its counters as named records.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let ms = json["measurements"].as_array().unwrap();
    assert_eq!(ms.len(), rows.len());
    for m in ms {
        let records = m["stats"]["records"].as_array().unwrap();
        let rays: u64 = records.iter().map(|r| r["rays"].as_u64().unwrap()).sum();
        assert_eq!(m["rays"].as_u64(), Some(rays));
        assert!(records.iter().all(|r| r["depth"].is_u64() && r["ray_type"].is_string()));
    }

    // Figures: the series each should have, with a marker per x position that has data.
    let deepest = wrt.max_depth_reached().unwrap().min(12) as usize;
    let types_present: Vec<RayType> = RayType::ALL.into_iter().filter(|k| wrt.by_type()[k.index()].rays > 0).collect();
    assert_eq!(types_present.len(), 4, "the default scene has every ray type");
    let fig6 = svg_series(&std::fs::read_to_string(dir.join("fig6_tests_vs_packet.svg")).unwrap());
    let want: Vec<(String, usize)> = types_present
        .iter()
        .flat_map(|k| [(format!("{} box", k.name()), 5), (format!("{} prim", k.name()), 5)])
        .collect();
    assert_eq!(fig6.iter().map(|s| (s.name.clone(), s.markers)).collect::<Vec<_>>(), want);
    let fig8 = svg_series(&std::fs::read_to_string(dir.join("fig8_tests_vs_depth.svg")).unwrap());
    let want: Vec<(String, usize)> = ["ray-type box", "ray-type prim", "runs box", "runs prim"]
        .iter()
        .map(|n| (n.to_string(), deepest + 1))
        .collect();
    assert_eq!(fig8.iter().map(|s| (s.name.clone(), s.markers)).collect::<Vec<_>>(), want);
    let coherence = svg_series(&std::fs::read_to_string(dir.join("coherence.svg")).unwrap());
    let mut want = Vec::new();
    for policy in ["ray-type", "runs"] {
        for k in &types_present {
            let depths = (0..=deepest).filter(|&d| wrt.bounces[d][k.index()].rays > 0).count();
            want.push((format!("{policy} {}", k.name()), depths));
        }
    }
    assert_eq!(coherence.iter().map(|s| (s.name.clone(), s.markers)).collect::<Vec<_>>(), want);
    for s in fig6.iter().chain(&fig8).chain(&coherence) {
        assert_eq!(s.declared_points, s.markers, "{s:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_quick_honours_scenes_and_writes_into_an_existing_folder() {
    let dir = temp_dir("scenes");
    let scenes = dir.join("scenes");
    std::fs::create_dir_all(&scenes).unwrap();
    let whitted = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/whitted.toml");
    std::fs::copy(&whitted, scenes.join("mine.toml")).unwrap();
    // Something that is not a scene is left alone; a scene that does not load is skipped with a note.
    std::fs::write(scenes.join("broken.toml"), "[camera\n").unwrap();
    let out_dir = dir.join("report");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(out_dir.join("README.md"), "mine").unwrap();
    let out =
        raystream(&["bench", "--quick", "--scenes", scenes.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("skipping"));
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(md.contains("- note: skipped broken:"), "{md}");
    let (_, rows) = markdown_table(&md, "## Work per ray, every configuration");
    assert!(rows.iter().all(|r| r[0] == "mine"), "only the given folder's scene: {rows:?}");
    assert_eq!(rows.len(), 2 * expected_configs().len());
    assert_eq!(std::fs::read_to_string(out_dir.join("README.md")).unwrap(), "mine");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_bench_arguments_fail_at_once_with_one_line() {
    let dir = temp_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("report");
    let fails = |args: &[&str], needle: &str| {
        let out = raystream(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        let first = err.lines().next().unwrap_or_default();
        assert!(first.starts_with("error: ") && first.contains(needle), "{args:?}: {err}");
        assert!(!report.exists(), "{args:?} left {}", report.display());
        first.to_string()
    };
    let out = ["--out", report.to_str().unwrap()];
    let missing = dir.join("nonexistent");
    let e = fails(&[&["bench", "--scenes", missing.to_str().unwrap()], &out[..]].concat(), "nonexistent");
    assert!(e.contains("No such file"), "{e}");
    // --quick does not hide a bad --scenes either.
    fails(&[&["bench", "--quick", "--scenes", missing.to_str().unwrap()], &out[..]].concat(), "nonexistent");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "").unwrap();
    fails(&[&["bench", "--scenes", empty.to_str().unwrap()], &out[..]].concat(), "no scene files (*.toml)");
    std::fs::write(empty.join("bad.toml"), "[camera\n").unwrap();
    fails(&[&["bench", "--scenes", empty.to_str().unwrap()], &out[..]].concat(), "none of its 1 scene file(s) loads");
    for flag in ["--reps", "--width"] {
        let e = fails(&[&["bench", "--quick", flag, "0"], &out[..]].concat(), flag);
        assert!(e.ends_with("must be at least 1"), "{e}");
    }
    // An existing file as --out: refused before any scene is loaded or rendered, the file untouched.
    let file = dir.join("a-file");
    std::fs::write(&file, "keep").unwrap();
    let e = fails(&["bench", "--quick", "--out", file.to_str().unwrap()], "a-file");
    assert!(e.contains("is not a folder"), "{e}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_library_bench_refuses_what_the_cli_guards() {
    let scene = BenchScene { name: "default".into(), scene: raystream::scene::default_scene() };
    let settings = BenchSettings {
        width: 8,
        reps: 0,
        threads: 1,
        packets: vec![PacketShape::new(2, 2).unwrap()],
        modes: vec![Mode::Rcs],
        quick: true,
        bvh_quality: BuildQuality::default(),
        kernels: BenchKernels::FASTEST,
        isa: raystream::simd::Isa::Scalar,
        clock: BenchClock::Wall,
    };
    let err = bench::run(std::slice::from_ref(&scene), &settings, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("repetition count must be at least 1"), "{err}");
    let zero_width = BenchSettings { width: 0, reps: 1, ..settings.clone() };
    assert!(bench::run(std::slice::from_ref(&scene), &zero_width, &mut |_| {}).is_err());
    assert!(bench::run(&[], &BenchSettings { reps: 1, ..settings.clone() }, &mut |_| {}).is_err());
    // And with a repetition, it measures: the baseline and each policy at 2x2, the same rays for all.
    let ms = bench::run(std::slice::from_ref(&scene), &BenchSettings { reps: 1, ..settings }, &mut |_| {}).unwrap();
    assert_eq!(ms.len(), 4);
    assert!(ms.iter().all(|m| m.rays == ms[0].rays && m.seconds.len() == 1));
    // The single-ray baseline on the BVH8 single-ray kernel, every packet configuration on the hybrid, both on
    // the SIMD path asked for; the hybrid counts its packets' node visits, the single-ray kernel none.
    let kernels: Vec<&str> = ms.iter().map(|m| m.kernel.as_str()).collect();
    assert_eq!(kernels, ["wide/scalar", "hybrid/scalar", "hybrid/scalar", "hybrid/scalar"]);
    assert_eq!(ms[0].stats.total().packet_nodes, 0);
    assert!(ms[1..].iter().all(|m| m.stats.total().packet_nodes > 0 && m.stats.total().occupancy() <= 1.0));
}
