//! `raystream bench --drt --quick` (issue 9 §7): the report's tables have the rows the paper's Tables 2 and 3 and
//! Figure 7 call for, their numbers agree with each other and with the library's ray counts, and every figure has
//! a series per policy and test kind with a marker per knob value. It renders rtrt and poolhall from scenes/ (the
//! quick run leaves the conference room out, so this test needs no ../shared).

mod report;

use std::path::{Path, PathBuf};
use std::process::Command;

use raystream::bench::{whitted_version, DrtSettings, Knob};
use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::{load_scene, Scene};
use report::{markdown_table, svg_series};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// scenes/NAME.toml at `width` pixels wide (the height keeps its aspect, as the bench does) and `spp`.
fn scene(name: &str, width: u32, spp: u32) -> Scene {
    let mut s = load_scene(&repo().join(format!("scenes/{name}.toml"))).unwrap();
    let aspect = s.image.height as f64 / s.image.width as f64;
    s.image.width = width;
    s.image.height = ((width as f64 * aspect).round() as u32).max(1);
    s.image.spp = spp;
    s
}

fn rays(scene: &Scene) -> u64 {
    Renderer::new(scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap().stats.total_rays()
}

fn num(cell: &str) -> f64 {
    cell.trim_end_matches('x').parse().unwrap_or_else(|_| panic!("{cell:?} is not a number"))
}

/// `"1.234 (0.567)"`: ray type, then single rays.
fn pair(cell: &str) -> (f64, f64) {
    let (a, b) = cell.split_once(" (").unwrap_or_else(|| panic!("{cell:?} is not 'A (B)'"));
    (num(a), num(b.trim_end_matches(')')))
}

/// Whether a printed ratio (2 decimals) is the quotient of two printed speeds (3 decimals), given the rounding.
fn agrees(ratio: f64, num: f64, den: f64) -> bool {
    let q = num / den;
    (ratio - q).abs() <= 0.005 + 1.01 * q * (0.0005 / num + 0.0005 / den) + 1e-9
}

#[test]
fn bench_drt_quick_writes_tables_and_figures_that_hold_together() {
    let dir = std::env::temp_dir().join(format!("raystream-bench-drt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["bench", "--drt", "--quick", "--out", dir.to_str().unwrap()])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    for name in raystream_report_files() {
        let line = format!("wrote {}", dir.join(name).display());
        assert!(stdout.lines().any(|l| l == line), "{line:?} not in {stdout}");
    }
    let settings = DrtSettings::new(true);
    let md = std::fs::read_to_string(dir.join("drt-report.md")).unwrap();
    assert!(md.contains("Quick smoke run") && md.contains("- commit: `"));
    for scene in ["rtrt", "poolhall"] {
        assert!(md.contains(&format!("- plan of {scene}: effects on: ")), "no plan of {scene}");
    }
    assert!(md.contains("- sampler: each scene's own (rtrt `owen-sobol-1`, poolhall `owen-sobol-1`)"), "{md}");

    // Table 2: a row per scene in the paper's order; each cell ray type (single); the ratio column the ratio of
    // the DRT and WRT cells; rays per frame the library's counts of the same renders.
    let (header, t2) = markdown_table(&md, "## Table 2");
    assert_eq!(header[..6], ["scene", "RCS", "WRT", "DRT", "DRT / WRT", "rays per frame (RCS / WRT / DRT)"]);
    assert_eq!(t2.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(), ["rtrt", "poolhall"]);
    for r in &t2 {
        let (rcs, wrt, drt) = (pair(&r[1]), pair(&r[2]), pair(&r[3]));
        for (rt, single) in [rcs, wrt, drt] {
            assert!(rt > 0.0 && single > 0.0, "{r:?}");
        }
        assert!(agrees(num(&r[4]), drt.0, wrt.0), "DRT / WRT: {r:?}");
        let s = scene(&r[0], settings.width, settings.spp);
        let whitted = whitted_version(&s);
        let mut rcs_scene = whitted.clone();
        rcs_scene.tree.max_depth = 0;
        let want = format!("{} / {} / {}", rays(&rcs_scene), rays(&whitted), rays(&s));
        assert_eq!(r[5], want, "{r:?}");
        // The paper's own figures, for comparison.
        assert!(r[6..].iter().all(|c| c.trim_end_matches('x').parse::<f64>().is_ok()), "{r:?}");
    }

    // The question itself: speed-ups consistent with Table 2's cells, lanes within a packet.
    let (_, cost) = markdown_table(&md, "## How much coherence blur costs");
    assert_eq!(cost.iter().map(|r| r[0].as_str()).collect::<Vec<_>>(), ["rtrt", "poolhall"]);
    for (r, t) in cost.iter().zip(&t2) {
        let (wrt, drt) = (pair(&t[2]), pair(&t[3]));
        assert!(agrees(num(&r[1]), wrt.0, wrt.1) && agrees(num(&r[2]), drt.0, drt.1), "{r:?} against {t:?}");
        let packet = settings.packet.rays() as f64;
        for c in [4, 5] {
            assert!((1.0..=packet).contains(&num(&r[c])), "{r:?}");
        }
        assert!(num(&r[6]) > 0.0 && num(&r[7]) > 0.0, "{r:?}");
    }

    // Table 3: on the first scene (no conference room here), a row per sample count, each traced as one pixel's
    // samples in a square packet, speed-up the ratio of the ray-type and single columns.
    let (header, t3) = markdown_table(&md, "## Table 3: DRT on rtrt");
    assert_eq!(header[..6], ["packet", "spp", "single rays", "runs", "ray type", "ray type / single"]);
    let want: Vec<(String, String)> = settings
        .table3_spp
        .iter()
        .map(|&n| (raystream::bench::pixel_packet(n).unwrap().to_string(), n.to_string()))
        .collect();
    assert_eq!(want, [("2x2".to_string(), "4".to_string()), ("4x4".to_string(), "16".to_string())]);
    assert_eq!(t3.iter().map(|r| (r[0].clone(), r[1].clone())).collect::<Vec<_>>(), want);
    for r in &t3 {
        let (single, runs, rt) = (num(&r[2]), num(&r[3]), num(&r[4]));
        assert!(single > 0.0 && runs > 0.0 && rt > 0.0, "{r:?}");
        assert!(agrees(num(&r[5]), rt, single), "{r:?}");
    }

    // The packet layouts: both per scene.
    let (_, layouts) = markdown_table(&md, "## Packets under distribution");
    let got: Vec<(&str, &str)> = layouts.iter().map(|r| (r[0].as_str(), r[1].as_str())).collect();
    assert_eq!(got, [("rtrt", "samples"), ("rtrt", "pixels"), ("poolhall", "samples"), ("poolhall", "pixels")]);

    // Every configuration: the JSON has each one, and its rays are its counters' sum.
    let (_, all) = markdown_table(&md, "## Every configuration");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("drt-results.json")).unwrap()).unwrap();
    let ms = json["results"]["measurements"].as_array().unwrap();
    assert_eq!(ms.len(), all.len());
    // Per scene: RCS and WRT (single, runs, ray type), DRT (single, runs, ray type, ray type in pixel packets);
    // then Table 3's three policies per sample count.
    assert_eq!(all.len(), 2 * (3 + 3 + 4) + 3 * settings.table3_spp.len());
    for (m, r) in ms.iter().zip(&all) {
        let records = m["stats"]["records"].as_array().unwrap();
        let sum: u64 = records.iter().map(|r| r["rays"].as_u64().unwrap()).sum();
        assert_eq!(m["rays"].as_u64(), Some(sum));
        assert_eq!(r[7], sum.to_string(), "{r:?}");
    }

    // Figure 7: a row and a marker per knob value and policy, the table's numbers the SVGs' series.
    let (_, f7) = markdown_table(&md, "## Figure 7");
    let sweeps = json["results"]["sweeps"].as_array().unwrap();
    assert_eq!(f7.len(), sweeps.len());
    assert_eq!(f7.len(), Knob::ALL.iter().map(|k| k.values().len() * 2).sum::<usize>());
    for (knob, file) in
        Knob::ALL.into_iter().zip(["fig7_aperture.svg", "fig7_light_size.svg", "fig7_glossy_exponent.svg"])
    {
        let rows: Vec<&Vec<String>> = f7.iter().filter(|r| r[0] == knob.name()).collect();
        let values: Vec<f64> = knob.values().iter().map(|&v| f64::from(v)).collect();
        for policy in ["ray-type", "runs"] {
            let got: Vec<f64> = rows.iter().filter(|r| r[2] == policy).map(|r| num(&r[1])).collect();
            assert_eq!(got, values, "{} {policy}", knob.name());
        }
        let svg = svg_series(&std::fs::read_to_string(dir.join(file)).unwrap());
        let want: Vec<(String, usize)> = ["ray-type box", "ray-type prim", "runs box", "runs prim"]
            .iter()
            .map(|n| (n.to_string(), values.len()))
            .collect();
        assert_eq!(svg.iter().map(|s| (s.name.clone(), s.markers)).collect::<Vec<_>>(), want, "{file}");
        for s in &svg {
            assert_eq!(s.declared_points, s.markers, "{file}: {s:?}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The files `bench --drt` writes.
fn raystream_report_files() -> [&'static str; 5] {
    ["drt-report.md", "drt-results.json", "fig7_aperture.svg", "fig7_light_size.svg", "fig7_glossy_exponent.svg"]
}

#[test]
fn bench_drt_refuses_a_missing_scene_folder_in_one_line() {
    let missing = Path::new("/nonexistent/raystream-scenes");
    let out = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["bench", "--drt", "--quick", "--scenes", missing.to_str().unwrap()])
        .args(["--out", std::env::temp_dir().join("raystream-bench-drt-never").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("nonexistent"), "{err}");
}

#[test]
fn bench_sampler_needs_drt() {
    let out = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["bench", "--quick", "--sampler", "stratified"])
        .args(["--out", std::env::temp_dir().join("raystream-bench-sampler-never").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--drt"), "{err}");
}
