//! `raystream accuracy --quick`: the sweep runs in seconds and writes a CSV and a plot; the error metrics behave.

use raystream::accuracy::{errors, Plan};

const CSV_HEADER: &str =
    "scene,knob,value,spp,cutoff,max_depth,triangle,boxes,seconds,rays,rmse,rel_mse,rmse_knob,rel_mse_knob";
use raystream::film::Image;
use std::process::Command;

#[test]
fn quick_sweep_writes_csv_and_svg() {
    let dir = std::env::temp_dir().join(format!("raystream-accuracy-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_raystream"))
        .args(["accuracy", "--quick", "--out"])
        .arg(&dir)
        .output()
        .expect("the binary runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("accuracy.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // The reference plus every setting of the quick plan, each with finite, non-negative numbers.
    assert_eq!(rows.len(), Plan::quick().settings.len() + 1);
    for r in &rows {
        assert_eq!(r.len(), CSV_HEADER.split(',').count());
        for v in &r[8..] {
            let v: f64 = v.parse().unwrap();
            assert!(v.is_finite() && v >= 0.0, "{r:?}");
        }
    }
    // Depth 1 loses the mirror and glass: more error than depth 50; the reference has none.
    let rmse_knob = |knob: &str, value: &str| -> f64 {
        rows.iter().find(|r| r[1] == knob && r[2] == value).unwrap()[12].parse().unwrap()
    };
    assert_eq!(rmse_knob("reference", "8 spp"), 0.0);
    assert!(rmse_knob("max_depth", "1") > 10.0 * rmse_knob("max_depth", "50"));
    assert!(rmse_knob("cutoff", "1e-6") == 0.0, "cutoff 1e-6 at 1 spp is the isolating reference");
    let svg = std::fs::read_to_string(dir.join("accuracy-default.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>") && svg.contains("polyline"));
    let knob = std::fs::read_to_string(dir.join("accuracy-default-knob.svg")).unwrap();
    assert!(knob.starts_with("<svg") && knob.contains("knob alone"));
    let _ = std::fs::remove_dir_all(&dir);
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
