//! Merging part files: check that the parts belong together and cover the render once, then add their sums.
//!
//! [`plan`] reads only the headers and refuses, naming the part, any part that does not belong with the first
//! (version, sampler, scene, image size, spp or settings differ) or that overlaps another; it also finds the
//! gaps the parts leave. [`MergePlan::merge`] then reads the pixels one part at a time into one image-sized
//! [`FilmSums`], which resolves to the single-machine image bit for bit when nothing is missing.

use std::path::{Path, PathBuf};

use crate::split::part::{read_header, read_part, PartHeader};
use crate::split::{describe, uncovered, Chunk, FilmSums, Region};
use crate::{Error, Result};

/// Parts checked against each other, before any pixel is read.
#[derive(Clone, Debug)]
pub struct MergePlan {
    paths: Vec<PathBuf>,
    headers: Vec<PartHeader>,
    missing: Vec<Chunk>,
}

/// Reads the headers of `paths` and checks that they can merge: the same version, sampler, scene, image size,
/// spp and settings as the first part, and no pixel sample in two parts (or twice in one). Errors are one line
/// naming the part at fault and, for a clash, the part it clashes with.
pub fn plan(paths: &[PathBuf]) -> Result<MergePlan> {
    let Some(first_path) = paths.first() else {
        return Err(Error::Setting("no parts to merge".into()));
    };
    let headers: Vec<PartHeader> = paths.iter().map(|p| read_header(p)).collect::<Result<_>>()?;
    let first = &headers[0];
    for (path, header) in paths.iter().zip(&headers).skip(1) {
        if let Some(why) = first.mismatch(header) {
            return Err(Error::invalid(path, format!("does not belong with {}: {why}", first_path.display())));
        }
    }
    // Every chunk against every later one: parts hold a handful of chunks, and a farm's split a few thousand.
    let chunks: Vec<(usize, Chunk)> =
        headers.iter().enumerate().flat_map(|(i, h)| h.chunks.iter().map(move |c| (i, *c))).collect();
    for (k, (i, a)) in chunks.iter().enumerate() {
        for (j, b) in &chunks[k + 1..] {
            if let Some(both) = a.intersect(b) {
                let msg = if i == j {
                    format!("its chunks overlap: {both} are in two of them")
                } else {
                    format!("overlaps {}: {both} are in both", paths[*i].display())
                };
                return Err(Error::invalid(&paths[*j], msg));
            }
        }
    }
    let all: Vec<Chunk> = chunks.iter().map(|(_, c)| *c).collect();
    let missing = uncovered(Chunk::full(first.width, first.height, first.spp), &all);
    Ok(MergePlan { paths: paths.to_vec(), headers, missing })
}

impl MergePlan {
    /// The pieces of the render that no part holds (empty when the parts cover it).
    pub fn missing(&self) -> &[Chunk] {
        &self.missing
    }

    /// Pixel samples of the render.
    pub fn total(&self) -> u64 {
        let h = &self.headers[0];
        Chunk::full(h.width, h.height, h.spp).volume()
    }

    /// Pixel samples no part holds.
    pub fn missing_samples(&self) -> u64 {
        self.missing.iter().map(Chunk::volume).sum()
    }

    /// One line on what is missing: the first few missing pieces, and how many more.
    pub fn describe_missing(&self) -> String {
        describe(&self.missing, 4)
    }

    /// Reads every part's pixels and adds them into one film of the whole image.
    pub fn merge(&self) -> Result<Merged> {
        let first = &self.headers[0];
        let mut sums = FilmSums::new(first.width, first.height, Region::full(first.width, first.height));
        for (path, header) in self.paths.iter().zip(&self.headers) {
            let part = read_part(path)?;
            // The file changed between the two reads (a task still writing, or rewritten): refuse, not guess.
            if part.header != *header {
                return Err(Error::invalid(path, "changed while the merge was reading it"));
            }
            sums.add(&part.sums).map_err(|e| Error::invalid(path, e))?;
        }
        let chunks = self.headers.iter().flat_map(|h| h.chunks.iter().copied()).collect();
        Ok(Merged { header: PartHeader { chunks, ..first.clone() }, sums, missing: self.missing.clone() })
    }
}

/// The merged film of a set of parts.
#[derive(Clone, Debug)]
pub struct Merged {
    /// What the parts share, with every part's chunks.
    pub header: PartHeader,
    /// The sums and counts of the whole image.
    pub sums: FilmSums,
    /// What no part held (empty for a complete merge).
    pub missing: Vec<Chunk>,
}

/// The header attribute of a partial merge's image, listing what is missing (one `chunk x0,y0,x1,y1 A..B` line
/// each, as in a part's header).
pub const MISSING_ATTRIBUTE: &str = "raystreamMissing";

impl Merged {
    /// Writes the image to `path` (by extension, like `raystream render -o`). A complete merge writes exactly the
    /// file the single-machine render writes. A partial one must go to an EXR, whose header then says it is
    /// partial and what is missing (`comments`, and [`MISSING_ATTRIBUTE`]); pixels with no samples are black,
    /// pixels with some are averaged over what they have.
    pub fn write(&self, path: &Path) -> Result<()> {
        let image = self.sums.resolve();
        if self.missing.is_empty() {
            return crate::output::write_image(path, image.width, image.height, &image.rgb);
        }
        if crate::output::ImageFormat::from_path(path)? != crate::output::ImageFormat::Exr {
            return Err(Error::invalid(
                path,
                "a partial merge must be written as .exr, whose header records what is missing",
            ));
        }
        let missing: u64 = self.missing.iter().map(Chunk::volume).sum();
        let total = Chunk::full(self.header.width, self.header.height, self.header.spp).volume();
        let comments = format!(
            "partial render: {missing} of {total} pixel samples are missing ({}); pixels are averaged over the samples \
             they have",
            describe(&self.missing, usize::MAX)
        );
        let list: String = self.missing.iter().map(|c| format!("chunk {} {}\n", c.region, c.samples)).collect();
        crate::output::write_exr_with(path, image.width, image.height, &image.rgb, |attributes| {
            use exr::meta::attribute::{AttributeValue, Text};
            attributes.comments = Some(Text::from(comments.as_str()));
            attributes.other.insert(Text::from(MISSING_ATTRIBUTE), AttributeValue::Text(Text::from(list.as_str())));
        })
    }
}
