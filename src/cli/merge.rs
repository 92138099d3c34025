//! `raystream merge`: join the part files of a split render into the image.
//!
//! Everything is checked before a pixel is read: the output name, that no part is given twice or is the output,
//! that the parts belong together (their headers), do not overlap, and (without `--partial`) leave no gap.

use std::path::PathBuf;
use std::time::Instant;

use raystream::output::{check_output_path, ImageFormat};
use raystream::split::merge::plan;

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
}

/// Runs `raystream merge`.
pub fn run(args: MergeArgs) -> anyhow::Result<()> {
    check_output_path(&args.output)?;
    let format = ImageFormat::from_path(&args.output)?;
    let others: Vec<(&str, &std::path::Path)> = args.parts.iter().map(|p| ("a part", p.as_path())).collect();
    super::refuse_same_file("-o", &args.output, &others)?;
    for (i, a) in args.parts.iter().enumerate() {
        if let Some(b) = args.parts[..i].iter().find(|b| super::same_file(a, b)) {
            anyhow::bail!("{}: given twice (also as {})", a.display(), b.display());
        }
    }
    let start = Instant::now();
    let plan = plan(&args.parts)?;
    if !plan.missing().is_empty() {
        let gap = format!(
            "the parts leave a gap: {} of {} pixel samples are in no part ({})",
            plan.missing_samples(),
            plan.total(),
            plan.describe_missing()
        );
        if !args.partial {
            anyhow::bail!("{gap}; give --partial to merge them anyway");
        }
        if format != ImageFormat::Exr {
            anyhow::bail!(
                "{}: {gap}; a partial merge must be written as .exr, whose header says so",
                args.output.display()
            );
        }
        if !args.quiet {
            eprintln!("warning: {gap}; writing a partial image");
        }
    }
    let merged = plan.merge()?;
    merged.write(&args.output)?;
    if !args.quiet {
        let h = &merged.header;
        say!(
            "merge  {:>8.3} s  {} parts, {} chunks of a {}x{} render at {} spp{}",
            start.elapsed().as_secs_f64(),
            args.parts.len(),
            h.chunks.len(),
            h.width,
            h.height,
            h.spp,
            if merged.missing.is_empty() { "" } else { " (partial)" }
        );
        say!("wrote {}", args.output.display());
    }
    Ok(())
}
