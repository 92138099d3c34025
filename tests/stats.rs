//! Per-bounce statistics: the library's `Stats`, the `--stats` JSON and the summary table agree; the counters are
//! identical whatever the thread count; counting never changes the image; `bench --quick` writes its report.

use std::process::Command;

use raystream::generate::PacketShape;
use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::stats::StatsFile;
use raystream::stream::RayType;

fn small_scene() -> raystream::scene::Scene {
    let mut scene = raystream::scene::default_scene();
    scene.image.width = 48;
    scene.image.height = 36;
    scene
}

fn options(packet: u32, threads: usize, count_work: bool) -> RenderOptions {
    RenderOptions { packet: PacketShape::new(packet, packet).unwrap(), threads, count_work, ..RenderOptions::default() }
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
    assert_eq!((file.policy.as_str(), file.packet.as_str(), file.width, file.height), ("runs", "4x4", 48, 36));

    let lib = Renderer::new(&small_scene()).unwrap().render(&Policy::Runs, &options(4, 1, true)).unwrap();
    assert_eq!(file.stats.counters(), lib.stats.counters(), "JSON and library disagree");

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

#[test]
fn bench_quick_writes_the_report() {
    let dir = std::env::temp_dir().join(format!("raystream-bench-{}", std::process::id()));
    let out =
        Command::new(env!("CARGO_BIN_EXE_raystream")).args(["bench", "--quick", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for name in ["report.md", "results.json", "fig6_tests_vs_packet.svg", "fig8_tests_vs_depth.svg", "coherence.svg"] {
        let len = std::fs::metadata(dir.join(name)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{name} missing or empty");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("Table 1") && md.contains("Table 2") && md.contains("Table 3") && md.contains("commit"));
    std::fs::remove_dir_all(&dir).ok();
}
