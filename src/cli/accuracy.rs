//! `raystream accuracy`: what each accuracy knob costs in time, as a CSV and one error–time plot per scene.

use std::path::PathBuf;

use raystream::accuracy::{csv_row, measure, svg, svg_knob, write_csv, Plan};
use raystream::scene::{default_scene, load_scene};

/// Arguments of `raystream accuracy`.
#[derive(clap::Args)]
pub struct AccuracyArgs {
    /// Scenes to measure: scene files, or `default` for the embedded scene. Default: the embedded scene.
    scenes: Vec<String>,
    /// Directory for `accuracy.csv` and per scene `accuracy-SCENE.svg` (error against the reference) and
    /// `accuracy-SCENE-knob.svg` (each knob's own error), created if missing.
    #[arg(long, default_value = "accuracy")]
    out: PathBuf,
    /// A sweep of seconds for CI: a 48x36 image, an 8-spp reference, one repeat, fewer settings.
    #[arg(long)]
    quick: bool,
    /// Image width (default 256, quick 48).
    #[arg(long)]
    width: Option<u32>,
    /// Image height (default 192, quick 36).
    #[arg(long)]
    height: Option<u32>,
    /// Samples per pixel of the reference render (default 64, quick 8).
    #[arg(long)]
    reference_spp: Option<u32>,
    /// Renders per setting; the median time is reported (default 3, quick 1).
    #[arg(long)]
    repeats: Option<usize>,
    /// Worker threads (default 1, so times measure the work, not the scheduling).
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

/// Runs `raystream accuracy`.
pub fn run(args: AccuracyArgs) -> anyhow::Result<()> {
    let mut plan = if args.quick { Plan::quick() } else { Plan::full() };
    plan.width = args.width.unwrap_or(plan.width);
    plan.height = args.height.unwrap_or(plan.height);
    plan.reference_spp = args.reference_spp.unwrap_or(plan.reference_spp);
    plan.repeats = args.repeats.unwrap_or(plan.repeats);
    plan.threads = args.threads;
    let names = if args.scenes.is_empty() { vec!["default".to_string()] } else { args.scenes.clone() };
    // Load everything first, so a bad path fails before minutes of rendering.
    let mut scenes = Vec::new();
    for name in &names {
        let scene = if name == "default" { default_scene() } else { load_scene(name.as_ref())? };
        let label = if name == "default" {
            "default".to_string()
        } else {
            PathBuf::from(name).file_stem().map_or(name.clone(), |s| s.to_string_lossy().into_owned())
        };
        scenes.push((label, scene));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", args.out.display()))?;
    println!("{}", raystream::accuracy::CSV_HEADER);
    let mut all = Vec::new();
    for (label, scene) in &scenes {
        let rows = measure(label, scene, &plan, &mut |m| println!("{}", csv_row(m)))?;
        let path = args.out.join(format!("accuracy-{label}.svg"));
        std::fs::write(&path, svg(label, &rows))
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
        let path = args.out.join(format!("accuracy-{label}-knob.svg"));
        std::fs::write(&path, svg_knob(label, &rows))
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
        all.extend(rows);
    }
    write_csv(&args.out.join("accuracy.csv"), &all)?;
    Ok(())
}
