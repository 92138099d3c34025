//! `raystream accuracy`: what each accuracy knob costs in time (measured by `raystream::accuracy`), written as a
//! CSV and two error–time plots per scene.

use std::path::PathBuf;

use raystream::accuracy::{measure, Plan};
use raystream::scene::{default_scene, load_scene};
use raystream::Error;

use super::at_least_one;
use crate::report::{self, accuracy::csv};

/// Arguments of `raystream accuracy`.
#[derive(clap::Args)]
pub struct AccuracyArgs {
    /// Scenes to measure: scene files, or `default` for the embedded scene. Default: the embedded scene.
    scenes: Vec<String>,
    /// Folder for `accuracy.csv` and per scene `accuracy-SCENE.svg` (error against the reference) and
    /// `accuracy-SCENE-knob.svg` (each knob's own error). Created if missing; an existing folder is fine (these
    /// files in it are replaced, other files are left alone).
    #[arg(long, default_value = "accuracy-report")]
    out: PathBuf,
    /// A sweep of seconds for CI: a 48x36 image, an 8-spp reference, one repeat, fewer settings.
    #[arg(long)]
    quick: bool,
    /// Image width (default 256, quick 48).
    #[arg(long, value_parser = at_least_one::<u32>)]
    width: Option<u32>,
    /// Image height (default 192, quick 36).
    #[arg(long, value_parser = at_least_one::<u32>)]
    height: Option<u32>,
    /// Samples per pixel of the reference render (default 64, quick 8).
    #[arg(long, value_parser = at_least_one::<u32>)]
    reference_spp: Option<u32>,
    /// Renders per setting; the median time is reported (default 3, quick 1).
    #[arg(long, value_parser = at_least_one::<usize>)]
    repeats: Option<usize>,
    /// Worker threads (default 1, so times measure the work, not the scheduling; 0 uses every core; capped at the
    /// hardware threads with a warning).
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

/// Runs `raystream accuracy`.
pub fn run(args: AccuracyArgs) -> anyhow::Result<()> {
    // `Error`'s message already ends with its cause; passing it on as a chain would print the cause twice.
    run_inner(args).map_err(|e| anyhow::anyhow!("{e}"))
}

fn run_inner(args: AccuracyArgs) -> Result<(), Error> {
    let mut plan = if args.quick { Plan::quick() } else { Plan::full() };
    plan.width = args.width.unwrap_or(plan.width);
    plan.height = args.height.unwrap_or(plan.height);
    plan.reference_spp = args.reference_spp.unwrap_or(plan.reference_spp);
    plan.repeats = args.repeats.unwrap_or(plan.repeats);
    plan.threads = super::resolve_threads(args.threads);
    let names = if args.scenes.is_empty() { vec!["default".to_string()] } else { args.scenes.clone() };
    let labels: Vec<String> = names
        .iter()
        .map(|name| {
            let stem = PathBuf::from(name).file_stem().map(|s| s.to_string_lossy().into_owned());
            if name == "default" {
                "default".to_string()
            } else {
                stem.unwrap_or_else(|| name.clone())
            }
        })
        .collect();
    if let Some((i, label)) = labels.iter().enumerate().find(|(i, l)| labels[..*i].contains(l)) {
        return Err(Error::Setting(format!(
            "accuracy: {} and {} would both write accuracy-{label}.svg; measure them in separate runs",
            names[labels.iter().position(|l| l == label).expect("found above")],
            names[i]
        )));
    }
    let mut files = vec!["accuracy.csv".to_string()];
    for label in &labels {
        files.push(format!("accuracy-{label}.svg"));
        files.push(format!("accuracy-{label}-knob.svg"));
    }
    // The output folder, then every scene, before minutes of rendering.
    report::check_folder(&args.out, files.iter().map(String::as_str))?;
    let mut scenes = Vec::new();
    for (name, label) in names.iter().zip(&labels) {
        let scene = if name == "default" { default_scene() } else { load_scene(name.as_ref())? };
        scenes.push((label, scene));
    }
    let mut all = Vec::new();
    let mut contents = Vec::new();
    for (label, scene) in &scenes {
        let rows = measure(label, scene, &plan, &mut |m| {
            eprintln!(
                "{label:<12} {:<10} {:<16} {:>8.3} s {:>11} rays   RMSE {:.3e}, of the knob alone {:.3e}",
                m.setting.knob, m.setting.value, m.seconds, m.rays, m.rmse, m.rmse_knob
            )
        })?;
        contents.push(report::accuracy::plot_total(label, &rows).into_bytes());
        contents.push(report::accuracy::plot_knob(label, &rows).into_bytes());
        all.extend(rows);
    }
    contents.insert(0, csv(&all).into_bytes());
    let named: Vec<(String, Vec<u8>)> = files.into_iter().zip(contents).collect();
    for path in report::write_files(&args.out, &named)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}
