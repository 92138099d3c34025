//! What accuracy costs in time: each accuracy knob of a render swept on its own, timed, and compared with a
//! high-quality reference render of the same scene.
//!
//! The knobs are samples per pixel, the ray-tree attenuation cutoff, the maximum depth, the triangle test
//! (watertight against Möller–Trumbore) and the box test (conservative against plain). Packet frustum culling (the
//! interval-arithmetic test of the packet kernel) is not a knob: it is conservative, so it never changes an image
//! and costs only time, which is the benchmarks' business.
//!
//! Every setting is compared with two images:
//!
//! - the **reference**: the scene at `reference_spp` samples, cutoff `1e-6`, depth 50, watertight and
//!   conservative tests. Its error is what a user sees, anti-aliasing included;
//! - the **isolating reference**: the same high-accuracy settings at the setting's own sample count, so only the
//!   knob being swept differs. Its error is the knob's own.
//!
//! Errors are RMSE over all channels, and relative MSE, `mean((x - r)^2 / (r^2 + 0.01))`, which weighs dark regions
//! by their own brightness (the `0.01` keeps black pixels finite).

use std::fmt::Write as _;
use std::path::Path;

use crate::bvh::{BoxTest, TriangleTest};
use crate::error::{Error, Result};
use crate::film::Image;
use crate::policy::Policy;
use crate::render::{RenderOptions, Renderer};
use crate::scene::Scene;

/// The `epsilon` of relative MSE: `(x - r)^2 / (r^2 + epsilon)`.
pub const REL_MSE_EPSILON: f64 = 0.01;

/// One point of a sweep: a render's accuracy settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// The knob this setting varies (`spp`, `cutoff`, `max_depth`, `triangle`, `boxes`).
    pub knob: &'static str,
    /// The knob's value, as printed in tables.
    pub value: String,
    /// Samples per pixel.
    pub spp: u32,
    /// Ray-tree attenuation cutoff.
    pub cutoff: f32,
    /// Maximum ray depth.
    pub max_depth: u32,
    /// Ray/triangle test.
    pub triangle: TriangleTest,
    /// Ray/box test.
    pub boxes: BoxTest,
}

/// A measured setting.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// Scene label.
    pub scene: String,
    /// The setting.
    pub setting: Setting,
    /// Median render time over the repeats, in seconds.
    pub seconds: f64,
    /// Rays traced in one render.
    pub rays: u64,
    /// RMSE against the reference.
    pub rmse: f64,
    /// Relative MSE against the reference.
    pub rel_mse: f64,
    /// RMSE against the isolating reference (same spp, every other knob at its accurate value).
    pub rmse_knob: f64,
    /// Relative MSE against the isolating reference.
    pub rel_mse_knob: f64,
}

/// How to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Image size every render uses (the scene's own is replaced).
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel of the reference.
    pub reference_spp: u32,
    /// Renders per setting; the median time is reported.
    pub repeats: usize,
    /// Worker threads (1 by default, so times do not depend on the machine's load balance).
    pub threads: usize,
    /// The settings to measure.
    pub settings: Vec<Setting>,
}

/// The accurate end of every knob: cutoff `1e-6`, depth 50, watertight, conservative.
pub fn accurate(spp: u32) -> Setting {
    Setting {
        knob: "reference",
        value: format!("{spp} spp"),
        spp,
        cutoff: 1e-6,
        max_depth: 50,
        triangle: TriangleTest::Watertight,
        boxes: BoxTest::Conservative,
    }
}

impl Plan {
    /// The full sweep: 256x192 pixels, a 64-spp reference, 3 repeats, one thread. Every knob but `spp` is swept at
    /// 1 spp, around the defaults (cutoff `1e-3`, depth 50, watertight, conservative).
    pub fn full() -> Plan {
        Plan { width: 256, height: 192, reference_spp: 64, repeats: 3, threads: 1, settings: sweep(false) }
    }

    /// A sweep for CI: 48x36 pixels, an 8-spp reference, one repeat, fewer settings. Seconds, not minutes.
    pub fn quick() -> Plan {
        Plan { width: 48, height: 36, reference_spp: 8, repeats: 1, threads: 1, settings: sweep(true) }
    }
}

/// The settings of a sweep, one knob at a time from the renderer's defaults at 1 spp.
pub fn sweep(quick: bool) -> Vec<Setting> {
    let base = Setting { knob: "", cutoff: 1e-3, ..accurate(1) };
    let mut out = Vec::new();
    let spps: &[u32] = if quick { &[1, 4] } else { &[1, 4, 16] };
    for &spp in spps {
        out.push(Setting { knob: "spp", value: spp.to_string(), spp, ..base.clone() });
    }
    let cutoffs: &[f32] = if quick { &[1e-1, 1e-3, 1e-6] } else { &[1e-1, 1e-2, 1e-3, 1e-4, 1e-6] };
    for &cutoff in cutoffs {
        out.push(Setting { knob: "cutoff", value: format!("{cutoff:e}"), cutoff, ..base.clone() });
    }
    let depths: &[u32] = if quick { &[1, 50] } else { &[1, 2, 4, 8, 50] };
    for &max_depth in depths {
        out.push(Setting { knob: "max_depth", value: max_depth.to_string(), max_depth, ..base.clone() });
    }
    for (triangle, name) in
        [(TriangleTest::Watertight, "watertight"), (TriangleTest::MollerTrumbore, "moller-trumbore")]
    {
        out.push(Setting { knob: "triangle", value: name.into(), triangle, ..base.clone() });
    }
    for (boxes, name) in [(BoxTest::Conservative, "conservative"), (BoxTest::Plain, "plain")] {
        out.push(Setting { knob: "boxes", value: name.into(), boxes, ..base.clone() });
    }
    out
}

/// `scene` with `setting`'s scene-side knobs at the plan's image size, and the render options of the rest.
fn prepare(scene: &Scene, plan: &Plan, setting: &Setting) -> (Scene, RenderOptions) {
    let mut s = scene.clone();
    s.image.width = plan.width;
    s.image.height = plan.height;
    s.image.spp = setting.spp;
    s.tree.cutoff = setting.cutoff;
    s.tree.max_depth = setting.max_depth;
    let options = RenderOptions {
        threads: plan.threads,
        triangle_test: setting.triangle,
        box_test: setting.boxes,
        ..RenderOptions::default()
    };
    (s, options)
}

/// One render of `scene` with `setting`: the image, its render time (BVH build excluded) and the rays traced.
fn render(scene: &Scene, plan: &Plan, setting: &Setting) -> Result<(Image, f64, u64)> {
    let (s, options) = prepare(scene, plan, setting);
    let out = Renderer::new(&s)?.render(&Policy::RayType, &options)?;
    Ok((out.image, out.elapsed.as_secs_f64(), out.stats.total_rays()))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// RMSE and relative MSE of `image` against `reference` over every channel.
///
/// # Panics
/// If the images differ in size.
pub fn errors(image: &Image, reference: &Image) -> (f64, f64) {
    assert_eq!(image.rgb.len(), reference.rgb.len(), "images differ in size");
    let (mut se, mut rel) = (0.0f64, 0.0f64);
    for (&x, &r) in image.rgb.iter().zip(&reference.rgb) {
        let d = (x as f64 - r as f64).powi(2);
        se += d;
        rel += d / ((r as f64).powi(2) + REL_MSE_EPSILON);
    }
    let n = image.rgb.len().max(1) as f64;
    ((se / n).sqrt(), rel / n)
}

/// Measures every setting of `plan` on `scene`, calling `progress` with each measurement as it is made.
pub fn measure(
    label: &str,
    scene: &Scene,
    plan: &Plan,
    progress: &mut dyn FnMut(&Measurement),
) -> Result<Vec<Measurement>> {
    if plan.width == 0 || plan.height == 0 || plan.reference_spp == 0 {
        return Err(Error::Setting("accuracy: image size and reference spp must be positive".into()));
    }
    let (reference, ref_seconds, ref_rays) = render(scene, plan, &accurate(plan.reference_spp))?;
    let mut out = Vec::new();
    let reference_row = Measurement {
        scene: label.into(),
        setting: accurate(plan.reference_spp),
        seconds: ref_seconds,
        rays: ref_rays,
        rmse: 0.0,
        rel_mse: 0.0,
        rmse_knob: 0.0,
        rel_mse_knob: 0.0,
    };
    progress(&reference_row);
    out.push(reference_row);
    // Images and errors from one render each (renders are deterministic).
    let mut isolating = std::collections::BTreeMap::new();
    let mut first = Vec::new();
    for setting in &plan.settings {
        let (image, seconds, rays) = render(scene, plan, setting)?;
        if let std::collections::btree_map::Entry::Vacant(e) = isolating.entry(setting.spp) {
            let iso = if setting.spp == plan.reference_spp {
                reference.clone()
            } else {
                render(scene, plan, &accurate(setting.spp))?.0
            };
            e.insert(iso);
        }
        let (rmse, rel_mse) = errors(&image, &reference);
        let (rmse_knob, rel_mse_knob) = errors(&image, &isolating[&setting.spp]);
        first.push((seconds, rays, rmse, rel_mse, rmse_knob, rel_mse_knob));
    }
    // Times from `repeats` further rounds over all settings, interleaved so that a change in the machine's load
    // spreads over every setting instead of biasing the ones measured while it lasted. The first round above is
    // the warm-up when there are repeats.
    let mut times: Vec<Vec<f64>> =
        first.iter().map(|f| if plan.repeats <= 1 { vec![f.0] } else { Vec::new() }).collect();
    let rounds = if plan.repeats > 1 { plan.repeats } else { 0 };
    for _ in 0..rounds {
        for (k, setting) in plan.settings.iter().enumerate() {
            let (s, options) = prepare(scene, plan, setting);
            let renderer = Renderer::new(&s)?;
            times[k].push(renderer.render(&Policy::RayType, &options)?.elapsed.as_secs_f64());
        }
    }
    for ((setting, f), t) in plan.settings.iter().zip(first).zip(times) {
        let (_, rays, rmse, rel_mse, rmse_knob, rel_mse_knob) = f;
        let m = Measurement {
            scene: label.into(),
            setting: setting.clone(),
            seconds: median(t),
            rays,
            rmse,
            rel_mse,
            rmse_knob,
            rel_mse_knob,
        };
        progress(&m);
        out.push(m);
    }
    Ok(out)
}

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str =
    "scene,knob,value,spp,cutoff,max_depth,triangle,boxes,seconds,rays,rmse,rel_mse,rmse_knob,rel_mse_knob";

/// One measurement as a CSV line (no newline).
pub fn csv_row(m: &Measurement) -> String {
    let s = &m.setting;
    format!(
        "{},{},{},{},{:e},{},{:?},{:?},{:.6},{},{:.6e},{:.6e},{:.6e},{:.6e}",
        m.scene.replace(',', ";"),
        s.knob,
        s.value,
        s.spp,
        s.cutoff,
        s.max_depth,
        s.triangle,
        s.boxes,
        m.seconds,
        m.rays,
        m.rmse,
        m.rel_mse,
        m.rmse_knob,
        m.rel_mse_knob
    )
}

/// Writes `rows` as CSV to `path`.
pub fn write_csv(path: &Path, rows: &[Measurement]) -> Result<()> {
    let mut text = String::from(CSV_HEADER);
    text.push('\n');
    for m in rows {
        text.push_str(&csv_row(m));
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// The error–time plane of one scene as a hand-written SVG: log time against log RMSE against the reference, one
/// colour and polyline per knob in sweep order, and the non-dominated settings (the frontier: nothing both faster
/// and more accurate) ringed. A zero RMSE is drawn at the bottom edge.
pub fn svg(scene: &str, rows: &[Measurement]) -> String {
    plot(&format!("{scene}: RMSE against the reference, against time"), "RMSE against the reference", rows, |m| m.rmse)
}

/// [`svg`] with each knob's own error: RMSE against the isolating reference (same spp, every other knob accurate).
/// At 1 spp anti-aliasing error hides every other knob in [`svg`]; this plot shows them.
pub fn svg_knob(scene: &str, rows: &[Measurement]) -> String {
    plot(&format!("{scene}: each knob's own RMSE, against time"), "RMSE of the knob alone", rows, |m| m.rmse_knob)
}

fn plot(title: &str, y_label: &str, rows: &[Measurement], error: fn(&Measurement) -> f64) -> String {
    const W: f64 = 720.0;
    const H: f64 = 480.0;
    const L: f64 = 80.0;
    const R: f64 = 170.0;
    const T: f64 = 40.0;
    const B: f64 = 60.0;
    let rows: Vec<&Measurement> = rows.iter().filter(|m| m.setting.knob != "reference").collect();
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let xs: Vec<f64> = rows.iter().map(|m| m.seconds).filter(|&v| positive(v)).collect();
    let ys: Vec<f64> = rows.iter().map(|m| error(m)).filter(|&v| positive(v)).collect();
    let range = |v: &[f64]| {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(0.0, f64::max);
        if lo.is_finite() && hi > 0.0 {
            ((lo.log10() - 0.1).floor(), (hi.log10() + 0.1).ceil())
        } else {
            (-3.0, 0.0)
        }
    };
    let ((x0, x1), (y0, y1)) = (range(&xs), range(&ys));
    let px = |v: f64| L + (v.max(1e-12).log10() - x0) / (x1 - x0).max(1e-9) * (W - L - R);
    let py = |v: f64| {
        if positive(v) {
            H - B - (v.log10() - y0) / (y1 - y0).max(1e-9) * (H - T - B)
        } else {
            H - B
        }
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{} (log-log)</text>"#,
        (L + W - R) / 2.0,
        escape(title)
    );
    // Grid and axes, one line per decade.
    for d in (x0 as i32)..=(x1 as i32) {
        let x = px(10f64.powi(d));
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{T}" x2="{x:.1}" y2="{}" stroke="#ddd"/><text x="{x:.1}" y="{}" text-anchor="middle">1e{d}</text>"##,
            H - B,
            H - B + 16.0
        );
    }
    for d in (y0 as i32)..=(y1 as i32) {
        let y = py(10f64.powi(d));
        let _ = writeln!(
            s,
            r##"<line x1="{L}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">1e{d}</text>"##,
            W - R,
            L - 6.0,
            y + 4.0
        );
    }
    let _ = writeln!(
        s,
        r#"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="black"/>"#,
        W - L - R,
        H - T - B
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">render time, seconds (median)</text>"#,
        (L + W - R) / 2.0,
        H - 18.0
    );
    let _ = writeln!(
        s,
        r#"<text x="18" y="{}" text-anchor="middle" transform="rotate(-90 18 {})">{}</text>"#,
        (T + H - B) / 2.0,
        (T + H - B) / 2.0,
        escape(y_label)
    );
    let colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
    let mut knobs: Vec<&str> = Vec::new();
    for m in &rows {
        if !knobs.contains(&m.setting.knob) {
            knobs.push(m.setting.knob);
        }
    }
    for (k, knob) in knobs.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let pts: Vec<&&Measurement> = rows.iter().filter(|m| m.setting.knob == *knob).collect();
        let line: Vec<String> = pts.iter().map(|m| format!("{:.1},{:.1}", px(m.seconds), py(error(m)))).collect();
        let _ =
            writeln!(s, r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="1.5"/>"#, line.join(" "));
        for m in &pts {
            let (x, y) = (px(m.seconds), py(error(m)));
            let _ = writeln!(
                s,
                r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"><title>{} = {}: {:.4} s, RMSE {:.3e}</title></circle>"#,
                knob,
                escape(&m.setting.value),
                m.seconds,
                error(m)
            );
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="10" fill="{colour}">{}</text>"#,
                x + 5.0,
                y - 5.0,
                escape(&m.setting.value)
            );
        }
        let ly = T + 16.0 + 20.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<circle cx="{}" cy="{}" r="4" fill="{colour}"/><text x="{}" y="{}">{knob}</text>"#,
            W - R + 16.0,
            ly - 4.0,
            W - R + 26.0,
            ly
        );
    }
    // The frontier: settings no other setting beats in both time and error.
    for m in &rows {
        let dominated = rows
            .iter()
            .any(|o| o.seconds <= m.seconds && error(o) <= error(m) && (o.seconds < m.seconds || error(o) < error(m)));
        if !dominated {
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="7" fill="none" stroke="black"/>"#,
                px(m.seconds),
                py(error(m))
            );
        }
    }
    let ly = T + 16.0 + 20.0 * knobs.len() as f64;
    let _ = writeln!(
        s,
        r#"<circle cx="{}" cy="{}" r="6" fill="none" stroke="black"/><text x="{}" y="{}">frontier</text>"#,
        W - R + 16.0,
        ly - 4.0,
        W - R + 26.0,
        ly
    );
    s.push_str("</svg>\n");
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
