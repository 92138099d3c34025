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
//!
//! This module measures and returns [`Measurement`]s; the CSV and the error–time plots are written by the
//! `raystream accuracy` command.

use crate::bvh::{BoxTest, TriangleTest};
use crate::error::{Error, Result};
use crate::film::Image;
use crate::policy::Policy;
use crate::render::{RenderOptions, Renderer};
use crate::scene::Scene;
use crate::stats::median;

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
    let (s, mut options) = prepare(scene, plan, setting);
    let renderer = Renderer::new(&s)?;
    // The queues grow with the plan's branching, as `render`'s do; the capacity never changes the image.
    options.queue_capacity = renderer.plan().queue_capacity(options.queue_capacity, options.packet.rays());
    let out = renderer.render(&Policy::RayType, &options)?;
    Ok((out.image, out.elapsed.as_secs_f64(), out.stats.total_rays()))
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
    if plan.repeats == 0 {
        return Err(Error::Setting("accuracy: the repeat count must be at least 1".into()));
    }
    if let Some(s) = plan.settings.iter().find(|s| s.spp == 0) {
        return Err(Error::Setting(format!("accuracy: setting {} = {} has 0 samples per pixel", s.knob, s.value)));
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
            // One time per setting at least: the first round's when `repeats` is 1, else `repeats` of them.
            seconds: median(&t).expect("repeats >= 1"),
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
