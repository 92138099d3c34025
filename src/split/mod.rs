//! Splitting a render into independent pieces of work, and merging their results exactly.
//!
//! A render is a box of work: every pixel of the image times every sample index `0..spp`. A [`Chunk`] is a
//! sub-box, a pixel [`Region`] times a [`SampleRange`] (issue 11 adds a frame). Any set of chunks that covers the
//! box once renders, chunk by chunk, on any number of machines, and merges to the single-machine image bit for
//! bit, because:
//!
//! - a camera ray's contribution depends only on its pixel, its sample index and the scene (with its total spp),
//!   never on the chunk, tile, packet or thread that traced it (see [`crate::rng`]);
//! - the film rounds each contribution once to fixed point and adds integers, and integer addition commutes;
//! - [`FilmSums`] keeps those integer sums and the sample count of every pixel, so parts merge by addition and
//!   resolve with the same division the single render makes.
//!
//! A part file ([`part`]) carries a worker's sums losslessly in OpenEXR, with what a merge checks: the scene's
//! hash, image size, spp, the settings that change the image, the raystream version and sampler, and the chunks
//! it holds. [`merge`] refuses parts that do not belong together, overlap or leave a gap.

pub mod merge;
pub mod part;

use std::fmt;
use std::str::FromStr;

use crate::film::{resolve_pixel, Image, Tile};

/// A rectangle of pixels in bounds form, `x0..x1` by `y0..y1` (half-open), as `--crop` and part files state it.
///
/// [`Tile`] is the unit a worker thread takes; a region is cut into tiles by [`Region::tiles`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    /// Left column (inclusive).
    pub x0: u32,
    /// Top row (inclusive).
    pub y0: u32,
    /// Right column (exclusive).
    pub x1: u32,
    /// Bottom row (exclusive).
    pub y1: u32,
}

impl Region {
    /// The region `x0..x1` by `y0..y1`, if it holds at least one pixel.
    pub fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> Option<Region> {
        (x0 < x1 && y0 < y1).then_some(Region { x0, y0, x1, y1 })
    }

    /// The whole `width` x `height` image.
    pub fn full(width: u32, height: u32) -> Region {
        Region { x0: 0, y0: 0, x1: width, y1: height }
    }

    /// Columns.
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    /// Pixels.
    pub fn area(&self) -> usize {
        self.width() as usize * self.height() as usize
    }

    /// The pixels in both, if any.
    pub fn intersect(&self, other: &Region) -> Option<Region> {
        Region::new(self.x0.max(other.x0), self.y0.max(other.y0), self.x1.min(other.x1), self.y1.min(other.y1))
    }

    /// True when every pixel of `other` is in `self`.
    pub fn contains(&self, other: &Region) -> bool {
        self.x0 <= other.x0 && self.y0 <= other.y0 && other.x1 <= self.x1 && other.y1 <= self.y1
    }

    /// The smallest region holding both.
    pub fn bounds(&self, other: &Region) -> Region {
        Region {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// The region's share of the image's tile grid: the `size` x `size` tiles of the whole image (as a full
    /// render cuts it), clipped to the region, row by row. Cutting a crop on the image's grid, not its own, gives
    /// each of its pixels the tile neighbours it has in a full render (the image does not depend on it).
    pub fn tiles(&self, size: u32) -> Vec<Tile> {
        let size = size.max(1);
        let snap = |v: u32| v / size * size;
        let mut tiles = Vec::new();
        for ty in (snap(self.y0)..self.y1).step_by(size as usize) {
            for tx in (snap(self.x0)..self.x1).step_by(size as usize) {
                let (x0, y0) = (tx.max(self.x0), ty.max(self.y0));
                let (x1, y1) = ((tx + size).min(self.x1), (ty + size).min(self.y1));
                tiles.push(Tile { x0, y0, width: x1 - x0, height: y1 - y0 });
            }
        }
        tiles
    }
}

impl fmt::Display for Region {
    /// `x0,y0,x1,y1`, the form `--crop` takes.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

impl FromStr for Region {
    type Err = String;

    /// Parses `x0,y0,x1,y1`: four whole numbers with `x0 < x1` and `y0 < y1` (`x1`, `y1` exclusive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let v: Vec<u32> = s.split(',').map(|t| t.trim().parse::<u32>()).collect::<Result<_, _>>().map_err(|_| {
            format!("'{s}' is not x0,y0,x1,y1 (four whole numbers, x1 and y1 exclusive), e.g. 0,0,320,240")
        })?;
        match v[..] {
            [x0, y0, x1, y1] => Region::new(x0, y0, x1, y1)
                .ok_or_else(|| format!("'{s}' holds no pixel: it needs x0 < x1 and y0 < y1 (x1 and y1 exclusive)")),
            _ => Err(format!("'{s}' is not x0,y0,x1,y1 (four whole numbers, x1 and y1 exclusive), e.g. 0,0,320,240")),
        }
    }
}

/// A half-open range of sample indices, `start..end`, out of the scene's samples per pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SampleRange {
    /// First sample index (inclusive).
    pub start: u32,
    /// Last sample index (exclusive).
    pub end: u32,
}

impl SampleRange {
    /// `start..end`, if it holds at least one sample.
    pub fn new(start: u32, end: u32) -> Option<SampleRange> {
        (start < end).then_some(SampleRange { start, end })
    }

    /// Every sample of a scene with `spp` samples per pixel.
    pub fn all(spp: u32) -> SampleRange {
        SampleRange { start: 0, end: spp }
    }

    /// Samples in the range.
    pub fn len(&self) -> u32 {
        self.end - self.start
    }

    /// True when the range holds no sample (never, for a range made by [`SampleRange::new`]).
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }

    /// The samples in both, if any.
    pub fn intersect(&self, other: &SampleRange) -> Option<SampleRange> {
        SampleRange::new(self.start.max(other.start), self.end.min(other.end))
    }
}

impl fmt::Display for SampleRange {
    /// `start..end`, the form `--samples` takes.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

impl FromStr for SampleRange {
    type Err = String;

    /// Parses `A..B` (`B` exclusive, `A < B`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("'{s}' is not A..B (whole numbers, B exclusive), e.g. 0..16");
        let (a, b) = s.split_once("..").ok_or_else(bad)?;
        let (a, b) = (a.trim().parse::<u32>().map_err(|_| bad())?, b.trim().parse::<u32>().map_err(|_| bad())?);
        SampleRange::new(a, b).ok_or_else(|| format!("'{s}' holds no sample: it needs A < B (B exclusive)"))
    }
}

/// One box of work: the samples `samples` of every pixel of `region`. Issue 11 (frames) adds a frame here.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Chunk {
    /// The pixels.
    pub region: Region,
    /// The sample indices, out of the scene's spp.
    pub samples: SampleRange,
}

impl Chunk {
    /// The whole render of a `width` x `height` image at `spp`.
    pub fn full(width: u32, height: u32, spp: u32) -> Chunk {
        Chunk { region: Region::full(width, height), samples: SampleRange::all(spp) }
    }

    /// Pixel samples in the chunk.
    pub fn volume(&self) -> u64 {
        self.region.area() as u64 * u64::from(self.samples.len())
    }

    /// True when every pixel sample of `self` is in `whole`.
    pub fn within(&self, whole: &Chunk) -> bool {
        self.intersect(whole) == Some(*self)
    }

    /// The pixel samples in both, if any.
    pub fn intersect(&self, other: &Chunk) -> Option<Chunk> {
        Some(Chunk { region: self.region.intersect(&other.region)?, samples: self.samples.intersect(&other.samples)? })
    }

    /// What is left of `self` once `other` is taken out: at most six disjoint chunks (none when `other` covers
    /// `self`, `self` itself when they do not meet).
    pub fn subtract(&self, other: &Chunk) -> Vec<Chunk> {
        let Some(cut) = self.intersect(other) else { return vec![*self] };
        let (r, c) = (self.region, cut.region);
        let mut left = Vec::with_capacity(6);
        let mut push = |region: Option<Region>, samples: Option<SampleRange>| {
            if let (Some(region), Some(samples)) = (region, samples) {
                left.push(Chunk { region, samples });
            }
        };
        let all = Some(self.samples);
        // Whole-width bands above and below the cut, then the parts left and right of it, then the cut's pixels
        // outside its sample range.
        push(Region::new(r.x0, r.y0, r.x1, c.y0), all);
        push(Region::new(r.x0, c.y1, r.x1, r.y1), all);
        push(Region::new(r.x0, c.y0, c.x0, c.y1), all);
        push(Region::new(c.x1, c.y0, r.x1, c.y1), all);
        push(Some(c), SampleRange::new(self.samples.start, cut.samples.start));
        push(Some(c), SampleRange::new(cut.samples.end, self.samples.end));
        left
    }

    /// `self` and `other` as one chunk, when together they are exactly a box (they share two extents and touch
    /// along the third).
    fn join(&self, other: &Chunk) -> Option<Chunk> {
        let (a, b) = (self.region, other.region);
        let same_x = a.x0 == b.x0 && a.x1 == b.x1;
        let same_y = a.y0 == b.y0 && a.y1 == b.y1;
        let same_s = self.samples == other.samples;
        let touch = |a0: u32, a1: u32, b0: u32, b1: u32| (a1 == b0 || b1 == a0).then(|| (a0.min(b0), a1.max(b1)));
        if same_x && same_y {
            let (start, end) = touch(self.samples.start, self.samples.end, other.samples.start, other.samples.end)?;
            return Some(Chunk { region: a, samples: SampleRange { start, end } });
        }
        if same_s && same_x {
            let (y0, y1) = touch(a.y0, a.y1, b.y0, b.y1)?;
            return Some(Chunk { region: Region { y0, y1, ..a }, samples: self.samples });
        }
        if same_s && same_y {
            let (x0, x1) = touch(a.x0, a.x1, b.x0, b.x1)?;
            return Some(Chunk { region: Region { x0, x1, ..a }, samples: self.samples });
        }
        None
    }
}

impl fmt::Display for Chunk {
    /// `pixels x0,y0,x1,y1 samples A..B`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "pixels {} samples {}", self.region, self.samples)
    }
}

/// `chunks` for people, in one line: the first `shown` of them (`pixels .. samples ..`, `; ` between), and how
/// many more there are.
pub fn describe(chunks: &[Chunk], shown: usize) -> String {
    let mut text: Vec<String> = chunks.iter().take(shown).map(Chunk::to_string).collect();
    if chunks.len() > shown {
        text.push(format!("and {} more", chunks.len() - shown));
    }
    text.join("; ")
}

/// What is left of `whole` once every chunk of `chunks` is taken out, as few disjoint chunks as a greedy join
/// finds: the gaps a set of parts leaves.
pub fn uncovered(whole: Chunk, chunks: &[Chunk]) -> Vec<Chunk> {
    let mut left = vec![whole];
    for chunk in chunks {
        left = left.iter().flat_map(|piece| piece.subtract(chunk)).collect();
        if left.is_empty() {
            break;
        }
    }
    // Subtraction cuts a gap along every neighbour's edges; join the pieces back into boxes where they line up.
    let mut joined = true;
    while joined {
        joined = false;
        'search: for i in 0..left.len() {
            for j in i + 1..left.len() {
                if let Some(both) = left[i].join(&left[j]) {
                    left[i] = both;
                    left.swap_remove(j);
                    joined = true;
                    break 'search;
                }
            }
        }
    }
    left.sort_by_key(|c| (c.samples.start, c.region.y0, c.region.x0));
    left
}

/// How to cut a render into `N` equal parts for `--part I/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitKind {
    /// Every pixel, a share of the sample indices: part `i` of `n` takes samples `i*spp/n .. (i+1)*spp/n`.
    Samples,
    /// Every sample, a rectangle of the image: an as-square-as-possible grid of `n` rectangles, row by row.
    Tiles,
}

impl SplitKind {
    /// The name `--split` takes.
    pub fn name(self) -> &'static str {
        match self {
            SplitKind::Samples => "samples",
            SplitKind::Tiles => "tiles",
        }
    }
}

impl FromStr for SplitKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "samples" => Ok(SplitKind::Samples),
            "tiles" => Ok(SplitKind::Tiles),
            _ => Err(format!("'{s}' is not a split: samples or tiles")),
        }
    }
}

/// The `n` chunks of a `width` x `height` render at `spp` cut `kind`-wise into parts of sizes that differ by at
/// most one row, column or sample. The error says why `n` parts cannot be made (more parts than samples, or
/// than pixels).
pub fn split(kind: SplitKind, n: u32, width: u32, height: u32, spp: u32) -> Result<Vec<Chunk>, String> {
    let cut = |len: u32, parts: u32, i: u32| (u64::from(len) * u64::from(i) / u64::from(parts)) as u32;
    match kind {
        SplitKind::Samples => {
            if n == 0 || n > spp {
                return Err(format!("{n} parts by samples need 1 to {spp} parts: the render has {spp} spp"));
            }
            let region = Region::full(width, height);
            Ok((0..n)
                .map(|i| Chunk { region, samples: SampleRange { start: cut(spp, n, i), end: cut(spp, n, i + 1) } })
                .collect())
        }
        SplitKind::Tiles => {
            // The grid columns x rows = n whose cells are closest to square.
            let cell_aspect = |cols: u32| {
                let rows = n / cols;
                ((f64::from(width) / f64::from(cols)) / (f64::from(height) / f64::from(rows))).ln().abs()
            };
            let grid = (1..=n)
                .filter(|&cols| n.is_multiple_of(cols) && cols <= width && n / cols <= height)
                .min_by(|&a, &b| cell_aspect(a).total_cmp(&cell_aspect(b)));
            let Some(cols) = grid else {
                return Err(format!("{n} parts by tiles do not fit a {width}x{height} image as a grid"));
            };
            let rows = n / cols;
            let samples = SampleRange::all(spp);
            Ok((0..rows)
                .flat_map(|r| (0..cols).map(move |c| (r, c)))
                .map(|(r, c)| Chunk {
                    region: Region {
                        x0: cut(width, cols, c),
                        y0: cut(height, rows, r),
                        x1: cut(width, cols, c + 1),
                        y1: cut(height, rows, r + 1),
                    },
                    samples,
                })
                .collect())
        }
    }
}

/// The exact fixed-point film of a render or part of one: per pixel the sums of the contributions of its samples
/// (in units of `1 / FIXED_SCALE`, as [`crate::film`] adds them) and how many samples were rendered.
///
/// Sums live on a `window` of the image (a part's bounding rectangle, or the whole image); pixels outside it have
/// no samples. Two films of the same image merge by addition ([`FilmSums::add`]) in any order, and
/// [`FilmSums::resolve`] divides each pixel by its own sample count exactly as the single render does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FilmSums {
    width: u32,
    height: u32,
    window: Region,
    sums: Vec<[u64; 3]>,
    counts: Vec<u32>,
}

impl FilmSums {
    /// A film with no samples on `window` of a `width` x `height` image. `window` is clipped to the image.
    pub fn new(width: u32, height: u32, window: Region) -> FilmSums {
        let window = window.intersect(&Region::full(width, height)).unwrap_or(Region { x0: 0, y0: 0, x1: 0, y1: 0 });
        FilmSums { width, height, window, sums: vec![[0; 3]; window.area()], counts: vec![0; window.area()] }
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixels the film stores.
    pub fn window(&self) -> Region {
        self.window
    }

    /// The sums of the window's pixels, row-major.
    pub fn sums(&self) -> &[[u64; 3]] {
        &self.sums
    }

    /// The sample counts of the window's pixels, row-major.
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// Index into the window's arrays of image pixel `(x, y)`, if the window holds it.
    fn index(&self, x: u32, y: u32) -> Option<usize> {
        let w = self.window;
        (w.x0 <= x && x < w.x1 && w.y0 <= y && y < w.y1)
            .then(|| (y - w.y0) as usize * w.width() as usize + (x - w.x0) as usize)
    }

    /// The sums and sample count of image pixel `(x, y)`; zeros outside the window.
    pub fn pixel(&self, x: u32, y: u32) -> ([u64; 3], u32) {
        self.index(x, y).map_or(([0; 3], 0), |i| (self.sums[i], self.counts[i]))
    }

    /// Adds a tile's sums (row-major over `tile`, from the renderer's film) rendered with `samples` samples per
    /// pixel. Saturating, as the film is: a saturated channel stays saturated however the parts are grouped.
    ///
    /// # Panics
    /// When `tile` is not inside the window or `sums` does not hold one entry per pixel of it: the renderer's
    /// own bookkeeping, not input.
    pub fn add_tile(&mut self, tile: Tile, sums: &[[u64; 3]], samples: u32) {
        assert_eq!(sums.len(), tile.area(), "one sum per pixel of the tile");
        for row in 0..tile.height {
            let start = self.index(tile.x0, tile.y0 + row).expect("the tile lies inside the film's window");
            let src = &sums[(row * tile.width) as usize..((row + 1) * tile.width) as usize];
            for (k, s) in src.iter().enumerate() {
                add_sum(&mut self.sums[start + k], s);
                self.counts[start + k] = self.counts[start + k].saturating_add(samples);
            }
        }
    }

    /// Adds `other`'s sums and counts into this film. The error says why they cannot merge: a different image
    /// size, or `other` reaching outside this film's window.
    pub fn add(&mut self, other: &FilmSums) -> Result<(), String> {
        if (other.width, other.height) != (self.width, self.height) {
            return Err(format!(
                "a {}x{} film cannot merge into a {}x{} one",
                other.width, other.height, self.width, self.height
            ));
        }
        let o = other.window;
        if o.area() == 0 {
            return Ok(());
        }
        if !self.window.contains(&o) {
            return Err(format!("pixels {o} reach outside the film's pixels {}", self.window));
        }
        for y in o.y0..o.y1 {
            let dst = self.index(o.x0, y).expect("inside, checked above");
            let src = other.index(o.x0, y).expect("inside its own window");
            for k in 0..o.width() as usize {
                add_sum(&mut self.sums[dst + k], &other.sums[src + k]);
                self.counts[dst + k] = self.counts[dst + k].saturating_add(other.counts[src + k]);
            }
        }
        Ok(())
    }

    /// The whole image: each pixel in the window is its sums divided by its sample count, exactly as the
    /// single-machine render divides by the scene's spp; a pixel with no samples is black.
    pub fn resolve(&self) -> Image {
        let mut image = Image::new(self.width, self.height);
        let w = self.window;
        for y in w.y0..w.y1 {
            let row = self.index(w.x0, y).expect("inside its own window");
            for k in 0..w.width() as usize {
                let dst = 3 * ((y * self.width + w.x0) as usize + k);
                image.rgb[dst..dst + 3].copy_from_slice(&resolve_pixel(&self.sums[row + k], self.counts[row + k]));
            }
        }
        image
    }

    /// The window's pixels resolved like [`FilmSums::resolve`], row-major: a part's own preview.
    pub fn resolve_window(&self) -> Vec<[f32; 3]> {
        self.sums.iter().zip(&self.counts).map(|(s, &n)| resolve_pixel(s, n)).collect()
    }

    /// Replaces the window's sums and counts (row-major): how a part file's contents come back.
    pub(crate) fn from_parts(
        width: u32,
        height: u32,
        window: Region,
        sums: Vec<[u64; 3]>,
        counts: Vec<u32>,
    ) -> FilmSums {
        debug_assert!(sums.len() == window.area() && counts.len() == window.area());
        FilmSums { width, height, window, sums, counts }
    }
}

fn add_sum(dst: &mut [u64; 3], src: &[u64; 3]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = d.saturating_add(*s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::film::FIXED_SCALE;

    fn chunk(x0: u32, y0: u32, x1: u32, y1: u32, s0: u32, s1: u32) -> Chunk {
        Chunk { region: Region::new(x0, y0, x1, y1).unwrap(), samples: SampleRange::new(s0, s1).unwrap() }
    }

    #[test]
    fn regions_and_ranges_parse_as_documented() {
        assert_eq!("0,0,320,240".parse::<Region>(), Ok(Region { x0: 0, y0: 0, x1: 320, y1: 240 }));
        assert_eq!(" 5, 6 ,7,8".parse::<Region>().unwrap().to_string(), "5,6,7,8");
        assert_eq!(
            "5,5,5,9".parse::<Region>(),
            Err("'5,5,5,9' holds no pixel: it needs x0 < x1 and y0 < y1 (x1 and y1 exclusive)".into())
        );
        let shape = "'1,2,3' is not x0,y0,x1,y1 (four whole numbers, x1 and y1 exclusive), e.g. 0,0,320,240";
        assert_eq!("1,2,3".parse::<Region>(), Err(shape.into()));
        assert!("1,2,3,-4".parse::<Region>().is_err());
        assert_eq!("4..12".parse::<SampleRange>(), Ok(SampleRange { start: 4, end: 12 }));
        assert_eq!("4..4".parse::<SampleRange>(), Err("'4..4' holds no sample: it needs A < B (B exclusive)".into()));
        assert_eq!(
            "4-8".parse::<SampleRange>(),
            Err("'4-8' is not A..B (whole numbers, B exclusive), e.g. 0..16".into())
        );
        assert_eq!(SampleRange { start: 2, end: 9 }.to_string(), "2..9");
    }

    #[test]
    fn a_region_takes_its_share_of_the_image_tile_grid() {
        let tiles = Region::new(10, 30, 70, 40).unwrap().tiles(32);
        let t = |x0, y0, width, height| Tile { x0, y0, width, height };
        assert_eq!(
            tiles,
            vec![
                t(10, 30, 22, 2),
                t(32, 30, 32, 2),
                t(64, 30, 6, 2),
                t(10, 32, 22, 8),
                t(32, 32, 32, 8),
                t(64, 32, 6, 8)
            ]
        );
        assert_eq!(Region::full(64, 33).tiles(32), Tile::grid(64, 33, 32));
    }

    #[test]
    fn subtraction_leaves_exactly_the_rest() {
        let whole = chunk(0, 0, 10, 8, 0, 6);
        let cut = chunk(2, 3, 5, 20, 1, 4);
        let rest = whole.subtract(&cut);
        let inside = whole.intersect(&cut).unwrap();
        assert_eq!(rest.iter().map(Chunk::volume).sum::<u64>() + inside.volume(), whole.volume());
        for (i, a) in rest.iter().enumerate() {
            assert!(a.intersect(&cut).is_none());
            assert!(rest[i + 1..].iter().all(|b| a.intersect(b).is_none()));
        }
        assert_eq!(whole.subtract(&chunk(20, 20, 30, 30, 0, 6)), vec![whole]);
        assert!(whole.subtract(&chunk(0, 0, 20, 20, 0, 9)).is_empty());
    }

    #[test]
    fn a_missing_tile_is_reported_as_one_box() {
        let parts = split(SplitKind::Tiles, 6, 90, 60, 8).unwrap();
        let whole = Chunk::full(90, 60, 8);
        assert!(uncovered(whole, &parts).is_empty());
        let without: Vec<Chunk> = parts.iter().copied().filter(|c| *c != parts[4]).collect();
        assert_eq!(uncovered(whole, &without), vec![parts[4]]);
        let halves = [chunk(0, 0, 90, 60, 0, 3), chunk(0, 0, 90, 30, 3, 8)];
        assert_eq!(uncovered(whole, &halves), vec![chunk(0, 30, 90, 60, 3, 8)]);
    }

    #[test]
    fn splits_cover_the_render_once_in_parts_of_nearly_equal_size() {
        for (kind, n) in [
            (SplitKind::Samples, 1),
            (SplitKind::Samples, 3),
            (SplitKind::Samples, 7),
            (SplitKind::Tiles, 1),
            (SplitKind::Tiles, 8),
            (SplitKind::Tiles, 7),
            (SplitKind::Tiles, 32),
        ] {
            let parts = split(kind, n, 50, 30, 7).unwrap();
            assert_eq!(parts.len(), n as usize);
            assert!(uncovered(Chunk::full(50, 30, 7), &parts).is_empty(), "{kind:?} {n}");
            assert_eq!(parts.iter().map(Chunk::volume).sum::<u64>(), 50 * 30 * 7, "{kind:?} {n}: no overlap");
        }
        let tiles = split(SplitKind::Tiles, 8, 640, 480, 1).unwrap();
        assert_eq!((tiles[0].region.width(), tiles[0].region.height()), (160, 240), "a 4x2 grid for 4:3");
        assert_eq!(
            split(SplitKind::Samples, 8, 4, 4, 4),
            Err("8 parts by samples need 1 to 4 parts: the render has 4 spp".into())
        );
        assert_eq!(
            split(SplitKind::Tiles, 7, 4, 4, 4),
            Err("7 parts by tiles do not fit a 4x4 image as a grid".into())
        );
    }

    #[test]
    fn sums_merge_by_addition_and_resolve_per_pixel() {
        let mut a = FilmSums::new(4, 3, Region::new(1, 0, 3, 2).unwrap());
        let tile = Tile { x0: 1, y0: 1, width: 2, height: 1 };
        a.add_tile(tile, &[[1 << 28, 0, 3], [u64::MAX, 2 << 28, 0]], 2);
        let mut whole = FilmSums::new(4, 3, Region::full(4, 3));
        whole.add(&a).unwrap();
        whole.add(&a).unwrap();
        assert_eq!(whole.pixel(1, 1), ([2 << 28, 0, 6], 4));
        assert_eq!(whole.pixel(2, 1), ([u64::MAX, 4 << 28, 0], 4), "saturating like the film");
        assert_eq!(whole.pixel(0, 0), ([0; 3], 0));
        let image = whole.resolve();
        assert_eq!(image.pixel(1, 1).to_array(), [0.5, 0.0, 6.0 / (4.0 * FIXED_SCALE) as f32]);
        assert_eq!(image.pixel(0, 0).to_array(), [0.0; 3]);
        assert_eq!(a.add(&whole), Err("pixels 0,0,4,3 reach outside the film's pixels 1,0,3,2".into()));
        assert!(whole.add(&FilmSums::new(5, 3, Region::full(5, 3))).is_err());
    }
}
