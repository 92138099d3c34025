//! `raystream merge`: join the part files of a split render into the image.
//!
//! Everything is checked before a pixel is read: the output name, that no part is given twice or is the output,
//! that the parts belong together (their headers), do not overlap, and (without `--partial`) leave no gap.

use std::path::{Path, PathBuf};
use std::time::Instant;

use raystream::output::{check_output_path, ImageFormat};
use raystream::split::merge::{plan, MergePlan};

/// Arguments of `raystream merge`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Part files, as `raystream render --crop/--samples/--part` writes them, in any order.
    #[arg(required = true, value_name = "PARTS")]
    parts: Vec<PathBuf>,
    /// Output image; the extension picks the format (.exr linear float, .png 8-bit sRGB). When the parts cover the
    /// render, this is the very file `raystream render -o FILE` writes.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Merge parts that leave a gap: pixels average the samples they have (black with none), and the EXR's header
    /// says it is partial and which pieces are missing (comments and the raystreamMissing attribute).
    #[arg(long)]
    partial: bool,
    /// Print nothing but errors.
    #[arg(short, long)]
    quiet: bool,
    /// Merge frames A..B (B exclusive; A..=B includes B; N is one frame) of parts that `raystream render --frames`
    /// wrote: every PARTS name and -o are numbered per frame as `render --frames` numbers -o (a run of `#`, else
    /// the number before the extension), and each frame's parts make that frame's image. Every frame's parts are
    /// checked before the first is merged.
    #[arg(long, value_name = "A..B", value_parser = super::frames::parse_frames)]
    frames: Option<std::ops::Range<u32>>,
}

/// Runs `raystream merge`.
pub fn run(args: MergeArgs) -> anyhow::Result<()> {
    let Some(frames) = args.frames.clone() else {
        let plan = check(&args.parts, &args.output, args.partial, args.quiet)?;
        return merge(&plan, &args.parts, &args.output, args.quiet);
    };
    let width = super::frames::digits(&frames);
    let files = |f: u32| {
        let parts: Vec<PathBuf> = args.parts.iter().map(|p| super::frames::frame_file(p, f, width)).collect();
        (parts, super::frames::frame_file(&args.output, f, width))
    };
    // Every frame's parts and output, checked before any frame is merged: a missing part of the last frame costs
    // a second, not the merge of the others.
    let mut plans = Vec::with_capacity(frames.len());
    for f in frames.clone() {
        let (parts, output) = files(f);
        plans.push(check(&parts, &output, args.partial, args.quiet).map_err(|e| anyhow::anyhow!("frame {f}: {e}"))?);
    }
    for (f, plan) in frames.zip(&plans) {
        let (parts, output) = files(f);
        merge(plan, &parts, &output, args.quiet)?;
    }
    Ok(())
}

/// Checks that `parts` can be merged into `output`: the output name, no part given twice or as the output, and
/// the parts' headers (which must cover the render unless `partial`). Returns the merge's plan.
fn check(parts: &[PathBuf], output: &Path, partial: bool, quiet: bool) -> anyhow::Result<MergePlan> {
    check_output_path(output)?;
    let format = ImageFormat::from_path(output)?;
    let others: Vec<(&str, &Path)> = parts.iter().map(|p| ("a part", p.as_path())).collect();
    super::refuse_same_file("-o", output, &others)?;
    for (i, a) in parts.iter().enumerate() {
        if let Some(b) = parts[..i].iter().find(|b| super::same_file(a, b)) {
            anyhow::bail!("{}: given twice (also as {})", a.display(), b.display());
        }
    }
    let plan = plan(parts)?;
    if !plan.missing().is_empty() {
        let gap = format!(
            "the parts leave a gap: {} of {} pixel samples are in no part ({})",
            plan.missing_samples(),
            plan.total(),
            plan.describe_missing()
        );
        if !partial {
            anyhow::bail!("{gap}; give --partial to merge them anyway");
        }
        if format != ImageFormat::Exr {
            anyhow::bail!("{}: {gap}; a partial merge must be written as .exr, whose header says so", output.display());
        }
        if !quiet {
            eprintln!("warning: {gap}; writing a partial image");
        }
    }
    Ok(plan)
}

/// Merges the checked `plan` of `parts` into `output`.
fn merge(plan: &MergePlan, parts: &[PathBuf], output: &Path, quiet: bool) -> anyhow::Result<()> {
    let start = Instant::now();
    let merged = plan.merge()?;
    merged.write(output)?;
    if !quiet {
        let h = &merged.header;
        say!(
            "merge  {:>8.3} s  {} parts, {} chunks of a {}x{} render at {} spp{}",
            start.elapsed().as_secs_f64(),
            parts.len(),
            h.chunks.len(),
            h.width,
            h.height,
            h.spp,
            if merged.missing.is_empty() { "" } else { " (partial)" }
        );
        say!("wrote {}", output.display());
    }
    Ok(())
}
