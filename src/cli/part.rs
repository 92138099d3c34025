//! The options of `raystream render` that render a part of a split render: `--crop`, `--samples`, `--part` and
//! `--split`. With any of them the output is a part file for `raystream merge`, not an image.

use std::path::Path;

use raystream::output::ImageFormat;
use raystream::scene::ImageSettings;
use raystream::split::{split, Chunk, Region, SampleRange, SplitKind};

/// Part options of `raystream render`, flattened into its arguments.
#[derive(clap::Args, Clone, Debug)]
pub struct PartArgs {
    /// Render only the pixels x0..x1 by y0..y1 (x1 and y1 exclusive) and write a part file (.exr) for
    /// `raystream merge`. May be given several times.
    #[arg(long, value_name = "x0,y0,x1,y1", conflicts_with = "part")]
    crop: Vec<Region>,
    /// Render only the sample indices A..B (B exclusive) out of the scene's spp, exactly as the whole render draws
    /// them, and write a part file (.exr). May be given several times (with --crop: every crop times every range).
    #[arg(long, value_name = "A..B", conflicts_with = "part")]
    samples: Vec<SampleRange>,
    /// Render part I of N equal parts (I from 1 to N; a list such as 1-4,7 renders several in one run, loading the
    /// scene and building the BVH once) and write them as one part file (.exr). May be given several times.
    #[arg(long, value_name = "I/N", value_parser = parse_parts)]
    part: Vec<PartSpec>,
    /// How --part cuts the render: samples (every pixel, a share of the samples) or tiles (every sample, a
    /// rectangle of an as-square-as-possible grid).
    #[arg(long, value_name = "samples|tiles", default_value = "samples", requires = "part")]
    split: SplitKind,
}

/// `I/N` of `--part`: which of `n` parts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartSpec {
    indices: Vec<u32>,
    n: u32,
}

/// Parses `I/N`, where `I` is a part number or a list of numbers and ranges (`3`, `1-4`, `1-3,7`: OpenJD's range
/// expressions, so a task chunk passes straight through), each from 1 to `N`.
fn parse_parts(s: &str) -> Result<PartSpec, String> {
    let bad = || format!("'{s}' is not I/N (I a part number from 1 to N, or a list such as 1-4,7)");
    let (list, n) = s.split_once('/').ok_or_else(bad)?;
    let n: u32 = n.trim().parse().map_err(|_| bad())?;
    let mut indices = Vec::new();
    for item in list.split(',') {
        let (a, b) = item.split_once('-').unwrap_or((item, item));
        let (a, b): (u32, u32) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if a < 1 || b < a || b > n {
            return Err(format!("'{s}': part {item} is not within 1..={n}"));
        }
        indices.extend(a..=b);
    }
    Ok(PartSpec { indices, n })
}

impl PartArgs {
    /// True when the run renders a part rather than the whole image.
    pub fn is_part(&self) -> bool {
        !self.crop.is_empty() || !self.samples.is_empty() || !self.part.is_empty()
    }

    /// Refuses, before any work, an output a part cannot be written to: a part file is an EXR.
    pub fn check_output(&self, output: &Path) -> anyhow::Result<()> {
        if self.is_part() && ImageFormat::from_path(output)? != ImageFormat::Exr {
            anyhow::bail!(
                "{}: a part (--crop, --samples, --part) is written as .exr, for `raystream merge`",
                output.display()
            );
        }
        Ok(())
    }

    /// The chunks to render for `image` (the scene's, after the command line's overrides), or `None` for the
    /// whole image. Errors say which option does not fit the image.
    pub fn chunks(&self, image: &ImageSettings) -> anyhow::Result<Option<Vec<Chunk>>> {
        let ImageSettings { width, height, spp, .. } = *image;
        if !self.part.is_empty() {
            let mut chunks = Vec::new();
            for spec in &self.part {
                let parts =
                    split(self.split, spec.n, width, height, spp).map_err(|e| anyhow::anyhow!("--part: {e}"))?;
                chunks.extend(spec.indices.iter().map(|&i| parts[i as usize - 1]));
            }
            return Ok(Some(chunks));
        }
        if !self.is_part() {
            return Ok(None);
        }
        let image_region = Region::full(width, height);
        for crop in &self.crop {
            if !image_region.contains(crop) {
                anyhow::bail!("--crop {crop} reaches outside the {width}x{height} image");
            }
        }
        for range in &self.samples {
            if range.end > spp {
                anyhow::bail!("--samples {range} reaches past the scene's {spp} spp");
            }
        }
        let crops = if self.crop.is_empty() { vec![image_region] } else { self.crop.clone() };
        let ranges = if self.samples.is_empty() { vec![SampleRange::all(spp)] } else { self.samples.clone() };
        Ok(Some(
            crops.iter().flat_map(|&region| ranges.iter().map(move |&samples| Chunk { region, samples })).collect(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn part_numbers_take_openjd_range_expressions() {
        let spec = |indices: Vec<u32>, n| Ok(PartSpec { indices, n });
        assert_eq!(parse_parts("3/8"), spec(vec![3], 8));
        assert_eq!(parse_parts("1-4/8"), spec(vec![1, 2, 3, 4], 8));
        assert_eq!(parse_parts("1-2,7/8"), spec(vec![1, 2, 7], 8));
        assert_eq!(parse_parts("0/8"), Err("'0/8': part 0 is not within 1..=8".into()));
        assert_eq!(parse_parts("9/8"), Err("'9/8': part 9 is not within 1..=8".into()));
        assert_eq!(parse_parts("4-2/8"), Err("'4-2/8': part 4-2 is not within 1..=8".into()));
        assert!(parse_parts("3").is_err() && parse_parts("a/8").is_err());
    }
}
