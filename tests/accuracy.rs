//! `raystream accuracy --quick`: the sweep runs in seconds and writes a CSV with a row per setting and two plots
//! with a series per knob, labels that do not overlap and axes fitted to the data; bad counts and output folders
//! are refused before work; the error metrics behave.

mod report;

use raystream::accuracy::{errors, measure, Plan};
use raystream::film::Image;
use report::{overlap, svg_coincident, svg_labels, svg_series};
use std::process::Command;

const CSV_HEADER: &str =
    "scene,knob,value,spp,cutoff,max_depth,triangle,boxes,seconds,rays,rmse,rel_mse,rmse_knob,rel_mse_knob";

fn raystream(args: &[&str], out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_raystream")).args(args).arg("--out").arg(out).output().expect("the binary runs")
}

/// The tick values of one axis (`xtick` or `ytick`) of a chart.
fn ticks(svg: &str, class: &str) -> Vec<f64> {
    svg.split(&format!("<text class=\"{class}\""))
        .skip(1)
        .map(|t| t[t.find('>').unwrap() + 1..t.find("</text>").unwrap()].parse().unwrap())
        .collect()
}

/// Checks one error–time plot: a series per knob in sweep order with a marker per setting, every setting labelled
/// once (alone or in the table of coincident points), no label over another or over a marker, and axes that fit
/// the data (`errors`: the plotted error of each setting; `seconds`: their times).
fn check_plot(svg: &str, knobs: &[(&str, usize)], errors: &[f64], seconds: &[f64]) {
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    let series = svg_series(svg);
    let got: Vec<(&str, usize)> = series.iter().map(|s| (s.name.as_str(), s.markers)).collect();
    assert_eq!(got, knobs);
    for s in &series {
        assert_eq!((s.declared_points, s.line_points), (s.markers, s.markers), "{s:?}");
    }
    let labels = svg_labels(svg);
    let table = svg_coincident(svg);
    let in_table: usize = table.iter().map(|(_, entries)| entries.len()).sum();
    let alone = labels.iter().filter(|(_, text)| !table.iter().any(|(letter, _)| letter == text)).count();
    assert_eq!(alone + in_table, errors.len(), "every setting is labelled once: {labels:?} {table:?}");
    for (letter, entries) in &table {
        assert!(entries.len() >= 2, "a letter names coincident points: {letter} {entries:?}");
        assert!(labels.iter().any(|(_, t)| t == letter), "letter {letter} is placed");
    }
    let markers: Vec<[f64; 4]> =
        series.iter().flat_map(|s| s.centres.iter()).map(|&(x, y)| [x - 3.5, y - 3.5, x + 3.5, y + 3.5]).collect();
    for (i, (a, ta)) in labels.iter().enumerate() {
        for (b, tb) in &labels[i + 1..] {
            assert!(!overlap(a, b), "labels {ta:?} and {tb:?} overlap");
        }
        for m in &markers {
            assert!(!overlap(a, m), "label {ta:?} covers a marker at {m:?}");
        }
    }
    // Fitted axes: the ticks bracket the data without wasting more than a nice step either side. On a linear axis
    // the range is under three times the data's; a logarithmic one appears only when the data span a decade.
    let fitted = |values: &[f64], ticks: &[f64], log: bool| {
        let positive: Vec<f64> = values.iter().copied().filter(|&v| v > 0.0).collect();
        let (lo, hi) = positive.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        let nonzero: Vec<f64> = ticks.iter().copied().filter(|&t| t > 0.0).collect();
        let (tlo, thi) = (nonzero[0], *nonzero.last().unwrap());
        assert_eq!(log, hi / lo >= 10.0, "log axis iff a decade: {lo}..{hi}, ticks {ticks:?}");
        if log {
            assert!(tlo <= lo * 1.0001 || values.contains(&0.0), "{ticks:?} vs {lo}");
            assert!(thi / tlo <= 10.0 * hi / lo, "{ticks:?} vs {lo}..{hi}");
        } else {
            let all_lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let t0 = ticks[0];
            assert!(t0 <= all_lo && thi >= hi, "{ticks:?} vs {all_lo}..{hi}");
            assert!(thi - t0 < 3.0 * (hi - all_lo), "{ticks:?} vs {all_lo}..{hi}");
        }
    };
    let y_caption = svg.split("rotate(-90)\" text-anchor=\"middle\">").nth(1).unwrap();
    fitted(errors, &ticks(svg, "ytick"), y_caption[..y_caption.find("</text>").unwrap()].ends_with("(log scale)"));
    let x_caption = svg.split("render time, seconds (median)").nth(1).unwrap();
    fitted(seconds, &ticks(svg, "xtick"), x_caption.starts_with(" (log scale)"));
}

#[test]
fn quick_sweep_writes_csv_and_plots() {
    let dir = std::env::temp_dir().join(format!("raystream-accuracy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = raystream(&["accuracy", "--quick"], &dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // It says where the files went.
    let stdout = String::from_utf8_lossy(&out.stdout);
    for name in ["accuracy.csv", "accuracy-default.svg", "accuracy-default-knob.svg"] {
        let line = format!("wrote {}", dir.join(name).display());
        assert!(stdout.lines().any(|l| l == line), "{line:?} not in {stdout}");
    }

    let csv = std::fs::read_to_string(dir.join("accuracy.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // The reference, then every setting of the quick plan in order, each with finite, non-negative numbers.
    let plan = Plan::quick();
    assert_eq!(rows.len(), plan.settings.len() + 1);
    assert_eq!((rows[0][1], rows[0][2]), ("reference", "8 spp"));
    for (r, s) in rows[1..].iter().zip(&plan.settings) {
        assert_eq!((r[0], r[1], r[2]), ("default", s.knob, s.value.as_str()));
        assert_eq!(r.len(), CSV_HEADER.split(',').count());
        for v in &r[8..] {
            let v: f64 = v.parse().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{r:?}");
        }
    }
    // Depth 1 loses the mirror and glass: more error than depth 50; the reference has none.
    let col = |knob: &str, value: &str, c: usize| -> f64 {
        rows.iter().find(|r| r[1] == knob && r[2] == value).unwrap()[c].parse().unwrap()
    };
    assert_eq!(col("reference", "8 spp", 12), 0.0);
    assert!(col("max_depth", "1", 12) > 10.0 * col("max_depth", "50", 12));
    assert!(col("cutoff", "1e-6", 12) == 0.0, "cutoff 1e-6 at 1 spp is the isolating reference");
    // Settings identical to the defaults trace identical rays.
    assert_eq!(col("spp", "1", 9), col("max_depth", "50", 9));

    let knobs = [("spp", 2), ("cutoff", 3), ("max_depth", 2), ("triangle", 2), ("boxes", 2)];
    let settings = &rows[1..];
    let column = |c: usize| -> Vec<f64> { settings.iter().map(|r| r[c].parse().unwrap()).collect() };
    let svg = std::fs::read_to_string(dir.join("accuracy-default.svg")).unwrap();
    check_plot(&svg, &knobs, &column(10), &column(8));
    let svg = std::fs::read_to_string(dir.join("accuracy-default-knob.svg")).unwrap();
    assert!(svg.contains("knob alone"));
    check_plot(&svg, &knobs, &column(12), &column(8));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_counts_and_output_folders_are_refused_before_work() {
    let dir = std::env::temp_dir().join(format!("raystream-accuracy-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for flag in ["--repeats", "--width", "--height", "--reference-spp"] {
        let out = raystream(&["accuracy", "--quick", flag, "0"], &dir);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        let first = err.lines().next().unwrap_or_default();
        assert!(first.contains(flag) && first.ends_with("must be at least 1"), "{flag}: {err}");
        assert!(!dir.exists(), "nothing written");
    }
    // An existing file as the output folder: refused at once, naming it, the file untouched.
    std::fs::write(&dir, "keep me").unwrap();
    let out = raystream(&["accuracy", "--quick"], &dir);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(&dir.display().to_string()) && err.contains("not a folder"), "{err}");
    assert_eq!(std::fs::read_to_string(&dir).unwrap(), "keep me");
    std::fs::remove_file(&dir).unwrap();
    // A missing parent folder is refused before the sweep, and leaves nothing behind.
    let nested = dir.join("a").join("b");
    std::fs::write(&dir, "").unwrap();
    let out = raystream(&["accuracy", "--quick"], &nested);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a folder"));
    std::fs::remove_file(&dir).unwrap();
}

#[test]
fn the_library_refuses_zero_repeats_without_panicking() {
    let mut scene = raystream::scene::default_scene();
    scene.image.width = 8;
    scene.image.height = 6;
    let plan = Plan { repeats: 0, ..Plan::quick() };
    let err = measure("default", &scene, &plan, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("repeat count must be at least 1"), "{err}");
    let plan = Plan { reference_spp: 0, ..Plan::quick() };
    assert!(measure("default", &scene, &plan, &mut |_| {}).is_err());
}

#[test]
fn error_metrics() {
    let mut a = Image::new(2, 1);
    a.rgb = vec![1.0, 0.0, 0.5, 0.0, 0.0, 0.0];
    assert_eq!(errors(&a, &a), (0.0, 0.0));
    let mut b = a.clone();
    b.rgb[0] = 2.0;
    let (rmse, rel) = errors(&b, &a);
    assert!((rmse - (1.0f64 / 6.0).sqrt()).abs() < 1e-12);
    assert!((rel - 1.0 / 1.01 / 6.0).abs() < 1e-12);
}
