//! Part files: a worker's exact film as an OpenEXR file, with what a merge must check in its header.
//!
//! A part file is an ordinary scan-line OpenEXR image (ZIP, lossless) that OpenEXR's tools and viewers read. Its
//! display window is the whole image and its data window the bounding rectangle of the chunks it holds. Channels:
//!
//! | channel | type | holds |
//! |---|---|---|
//! | `R`, `G`, `B` | half | a preview: the part's own average per pixel (not used by merging) |
//! | `count` | uint | samples rendered in the pixel |
//! | `sum.R.hi`, `sum.R.lo` (and `G`, `B`) | uint | the pixel's fixed-point sum (2^-28 units), high and low 32 bits |
//!
//! The header has one string attribute, `raystreamPart`, with one `key value` line each (all required):
//!
//! ```text
//! format raystream-part 1
//! version 0.1.0
//! sampler owen-sobol-1
//! scene 5f1c0e9a2b7d4c11
//! image 640x480
//! spp 16
//! settings max-depth 50, cutoff 0.001, light-samples 1, glossy-samples 1, triangles watertight, boxes conservative
//! fixed-scale 268435456
//! chunk 0,0,640,480 0..4
//! chunk 0,0,640,480 8..12
//! ```
//!
//! `chunk` lines (one or more) list the boxes of work the part holds, region then sample range. The standard
//! `software` and `comments` attributes say the same for people. Only one custom attribute is written because the
//! `exr` crate writes custom attributes in hash-map order: with one, a part's bytes depend on nothing but its
//! contents, so parts rendered with any policy, packet size or thread count are identical files.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Cursor;
use std::path::Path;

use crate::film::FIXED_SCALE;
use crate::output::write_atomic;
use crate::render::RenderOptions;
use crate::scene::{Geometry, Scene};
use crate::split::{Chunk, FilmSums, Region};
use crate::{Error, Result};

/// The header attribute that marks a raystream part file and holds its [`PartHeader`].
pub const ATTRIBUTE: &str = "raystreamPart";

/// The format line of the current part file layout; a change of layout changes the number.
pub const FORMAT: &str = "raystream-part 1";

/// What a part says about itself: everything that must match for parts to merge, and the chunks it holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartHeader {
    /// The raystream version that rendered it.
    pub version: String,
    /// The sampler that chose its samples ([`crate::rng::SamplerKind::name`]).
    pub sampler: String,
    /// [`scene_hash`] of the scene, as 16 hex digits.
    pub scene: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The scene's samples per pixel (of which the chunks hold some).
    pub spp: u32,
    /// The settings beyond the scene that change the image ([`image_settings`]).
    pub settings: String,
    /// The boxes of work the part holds, in the order they were given.
    pub chunks: Vec<Chunk>,
}

impl PartHeader {
    /// The header of a part holding `chunks` of `scene` rendered with `options`. Only the options that change the
    /// image are recorded: never the policy, packet size or thread count, which do not.
    pub fn new(scene: &Scene, options: &RenderOptions, chunks: Vec<Chunk>) -> PartHeader {
        PartHeader {
            version: env!("CARGO_PKG_VERSION").to_string(),
            sampler: scene.image.sampler.name().to_string(),
            scene: format!("{:016x}", scene_hash(scene)),
            width: scene.image.width,
            height: scene.image.height,
            spp: scene.image.spp,
            settings: image_settings(scene, options),
            chunks,
        }
    }

    /// The smallest rectangle holding every chunk's pixels: the part's data window.
    pub fn window(&self) -> Region {
        let mut regions = self.chunks.iter().map(|c| c.region);
        let first = regions.next().unwrap_or(Region { x0: 0, y0: 0, x1: 0, y1: 0 });
        regions.fold(first, |a, b| a.bounds(&b))
    }

    /// Why a part with header `other` cannot merge with this one, if it cannot: the first of version, sampler,
    /// scene, image size, spp and settings that differ, with both values. The chunks are not compared.
    pub fn mismatch(&self, other: &PartHeader) -> Option<String> {
        let differ =
            |what: &str, mine: &str, theirs: &str| (mine != theirs).then(|| format!("{what} {theirs}, not {mine}"));
        differ("made by raystream", &self.version, &other.version)
            .or_else(|| differ("sampled by", &self.sampler, &other.sampler))
            .or_else(|| differ("rendered from a different scene: hash", &self.scene, &other.scene))
            .or_else(|| {
                let size = |h: &PartHeader| format!("{}x{}", h.width, h.height);
                differ("has image size", &size(self), &size(other))
            })
            .or_else(|| differ("has spp", &self.spp.to_string(), &other.spp.to_string()))
            .or_else(|| differ("has settings", &self.settings, &other.settings))
    }

    /// The header as the `raystreamPart` attribute's text.
    pub fn to_text(&self) -> String {
        let mut text = format!(
            "format {FORMAT}\nversion {}\nsampler {}\nscene {}\nimage {}x{}\nspp {}\nsettings {}\nfixed-scale {}\n",
            self.version, self.sampler, self.scene, self.width, self.height, self.spp, self.settings, FIXED_SCALE
        );
        for c in &self.chunks {
            let _ = writeln!(text, "chunk {} {}", c.region, c.samples);
        }
        text
    }

    /// Parses the `raystreamPart` attribute's text; the error says what is wrong, for the caller to name the file.
    pub fn from_text(text: &str) -> std::result::Result<PartHeader, String> {
        let mut fields: HashMap<&str, &str> = HashMap::new();
        let mut chunks = Vec::new();
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let (key, value) = line.split_once(' ').ok_or_else(|| format!("'{line}' is not 'key value'"))?;
            if key == "chunk" {
                let (region, samples) =
                    value.split_once(' ').ok_or_else(|| format!("chunk '{value}' is not 'x0,y0,x1,y1 A..B'"))?;
                chunks.push(Chunk { region: region.parse()?, samples: samples.parse()? });
            } else if fields.insert(key, value).is_some() {
                return Err(format!("'{key}' is given twice"));
            }
        }
        let mut take = |key: &str| fields.remove(key).ok_or_else(|| format!("it has no '{key}' line"));
        let format = take("format")?;
        if format != FORMAT {
            return Err(format!("its format is '{format}'; this raystream reads '{FORMAT}'"));
        }
        let number = |key: &str, v: &str| v.parse::<u32>().map_err(|_| format!("{key} '{v}' is not a whole number"));
        let (version, sampler, scene) = (take("version")?, take("sampler")?, take("scene")?);
        let image = take("image")?;
        let (w, h) = image.split_once('x').ok_or_else(|| format!("image '{image}' is not WxH"))?;
        let (width, height) = (number("image width", w)?, number("image height", h)?);
        let spp = number("spp", take("spp")?)?;
        let settings = take("settings")?;
        let scale = take("fixed-scale")?;
        if scale != FIXED_SCALE.to_string() {
            return Err(format!("its fixed-point scale is {scale}; this raystream's is {FIXED_SCALE}"));
        }
        if let Some(key) = fields.keys().next() {
            return Err(format!("it has an unknown '{key}' line"));
        }
        if chunks.is_empty() {
            return Err("it lists no chunk".into());
        }
        let whole = Chunk::full(width, height, spp);
        if let Some(c) = chunks.iter().find(|c| !c.within(&whole)) {
            return Err(format!("its chunk {c} reaches outside the {width}x{height} image at {spp} spp"));
        }
        Ok(PartHeader {
            version: version.into(),
            sampler: sampler.into(),
            scene: scene.into(),
            width,
            height,
            spp,
            settings: settings.into(),
            chunks,
        })
    }
}

/// A part: its header and its film.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    /// What the part is.
    pub header: PartHeader,
    /// Its sums and counts, on the header's window.
    pub sums: FilmSums,
}

/// A hash of everything in `scene` that decides the image except the image settings (size and spp are recorded
/// on their own, the tree settings in [`image_settings`]): geometry, materials, lights, camera and background. It
/// is FNV-1a over the geometry's bit patterns and the other values' `Debug` text (whose floats print as their
/// shortest exact form), so it is the same on every machine and build of one raystream version. The conference
/// room's 331k triangles hash in about 10 ms.
pub fn scene_hash(scene: &Scene) -> u64 {
    // Destructured in full, so that a field added to `Scene` or `Geometry` fails to compile here until it is hashed
    // or excused.
    let Scene {
        geometry,
        materials,
        lights,
        camera,
        image: _,
        tree: _,
        background,
        warnings: _,
        frame,
        camera_motion,
        shutter_geometry,
    } = scene;
    let Geometry { positions, indices, material_of, normals, normal_indices } = geometry;
    let mut hash = Fnv1a(0xcbf2_9ce4_8422_2325);
    fn bits(v: &[glam::Vec3]) -> impl Iterator<Item = u32> + '_ {
        v.iter().flat_map(|p| p.to_array().map(f32::to_bits))
    }
    hash.words(positions.len(), bits(positions));
    hash.words(indices.len(), indices.iter().flatten().copied());
    hash.words(material_of.len(), material_of.iter().copied());
    hash.words(normals.len(), bits(normals));
    hash.words(normal_indices.len(), normal_indices.iter().flatten().copied());
    let _ = write!(hash, "{materials:?}\n{lights:?}\n{camera:?}\n{background:?}");
    // A still hashes as it always has; a frame of an animation, or a camera over a shutter, is another image.
    if frame.is_some() || camera_motion.is_some() {
        let _ = write!(hash, "\n{frame:?}\n{camera_motion:?}");
    }
    // Moving geometry over an open shutter: its keys' times and vertices.
    if let Some(g) = shutter_geometry {
        let _ = write!(hash, "\n{:?}", g.times);
        for (p, n) in g.positions.iter().zip(&g.normals) {
            hash.words(p.len(), bits(p));
            hash.words(n.len(), bits(n));
        }
    }
    hash.0
}

/// The settings beyond the scene's geometry and shading that change the image: the ray-tree limits and the
/// intersection tests. Policy, packet size, tile size and thread count are left out because they never change it.
pub fn image_settings(scene: &Scene, options: &RenderOptions) -> String {
    let name = |debug: String| debug.to_ascii_lowercase();
    format!(
        "max-depth {}, cutoff {:?}, light-samples {}, glossy-samples {}, triangles {}, boxes {}",
        scene.tree.max_depth,
        scene.tree.cutoff,
        scene.tree.light_samples,
        scene.tree.glossy_samples,
        name(format!("{:?}", options.triangle_test)),
        name(format!("{:?}", options.box_test))
    )
}

/// 64-bit FNV-1a, fed bytes, little-endian words, or `Debug` text through `fmt::Write` (no string of it made).
struct Fnv1a(u64);

impl Fnv1a {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// An array's length, then its words: where one array ends and the next begins is part of what is hashed.
    fn words(&mut self, len: usize, words: impl Iterator<Item = u32>) {
        self.bytes(&(len as u64).to_le_bytes());
        for w in words {
            self.bytes(&w.to_le_bytes());
        }
    }
}

impl std::fmt::Write for Fnv1a {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.bytes(s.as_bytes());
        Ok(())
    }
}

const SUM_CHANNELS: [[&str; 2]; 3] = [["sum.R.hi", "sum.R.lo"], ["sum.G.hi", "sum.G.lo"], ["sum.B.hi", "sum.B.lo"]];

/// Writes `sums` with `header` to `path` as a part file (through [`write_atomic`]). `sums` must be on the
/// header's window.
pub fn write_part(path: &Path, header: &PartHeader, sums: &FilmSums) -> crate::Result<()> {
    use exr::prelude::*;
    let window = header.window();
    if sums.window() != window || (sums.width(), sums.height()) != (header.width, header.height) {
        let msg = format!("a film on pixels {} does not fit a part holding pixels {window}", sums.window());
        return Err(crate::Error::invalid(path, msg));
    }
    let preview = sums.resolve_window();
    let half = |c: usize| FlatSamples::F16(preview.iter().map(|p| f16::from_f32(p[c])).collect());
    let word = |c: usize, high: bool| {
        FlatSamples::U32(sums.sums().iter().map(|s| if high { (s[c] >> 32) as u32 } else { s[c] as u32 }).collect())
    };
    let mut channels = SmallVec::new();
    for (c, name) in ["R", "G", "B"].into_iter().enumerate() {
        channels.push(AnyChannel::new(name, half(c)));
        channels.push(AnyChannel::new(SUM_CHANNELS[c][0], word(c, true)));
        channels.push(AnyChannel::new(SUM_CHANNELS[c][1], word(c, false)));
    }
    channels.push(AnyChannel::new("count", FlatSamples::U32(sums.counts().to_vec())));
    let mut attributes = LayerAttributes {
        layer_position: Vec2(window.x0 as i32, window.y0 as i32),
        software_name: Some(Text::from(format!("raystream {}", header.version).as_str())),
        comments: Some(Text::from(describe(header).as_str())),
        ..LayerAttributes::default()
    };
    attributes.other.insert(Text::from(ATTRIBUTE), AttributeValue::Text(Text::from(header.to_text().as_str())));
    let size = (window.width() as usize, window.height() as usize);
    let layer = Layer::new(size, attributes, Encoding::SMALL_LOSSLESS, AnyChannels::sort(channels));
    let mut image = Image::from_layer(layer);
    image.attributes.display_window = IntegerBounds::from_dimensions((header.width as usize, header.height as usize));
    let mut bytes = Cursor::new(Vec::new());
    image.write().to_buffered(&mut bytes).map_err(|e| crate::Error::invalid(path, format!("encoding OpenEXR: {e}")))?;
    write_atomic(path, &bytes.into_inner())
}

/// The `comments` line of a part: what it holds, for people reading the header.
fn describe(header: &PartHeader) -> String {
    format!(
        "raystream part of a {}x{} render at {} spp: {}. Merge the parts with `raystream merge`.",
        header.width,
        header.height,
        header.spp,
        crate::split::describe(&header.chunks, usize::MAX)
    )
}

/// Why a file without the attribute is refused.
pub const NOT_A_PART: &str =
    "is not a raystream part (no raystreamPart attribute); parts come from `raystream render --crop/--samples/--part`";

/// The header text of `path`'s `raystreamPart` attribute, reading the file's header only.
fn header_text(path: &Path, headers: &[exr::meta::header::Header]) -> Result<String> {
    let not_part = || Error::invalid(path, NOT_A_PART);
    let header = headers.first().ok_or_else(not_part)?;
    match header.own_attributes.other.get(&exr::meta::attribute::Text::from(ATTRIBUTE)) {
        Some(exr::meta::attribute::AttributeValue::Text(text)) => Ok(text.to_string()),
        _ => Err(not_part()),
    }
}

/// Reads the header of the part file `path` (not its pixels). Errors name the file.
pub fn read_header(path: &Path) -> Result<PartHeader> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let meta = exr::meta::MetaData::read_from_buffered(std::io::BufReader::new(file), false)
        .map_err(|e| Error::invalid(path, format!("is not a readable OpenEXR file: {e}")))?;
    let header = parse_header(path, &header_text(path, &meta.headers)?)?;
    let h = &meta.headers[0];
    let window = header.window();
    let data = (h.own_attributes.layer_position, h.layer_size);
    let expected = (
        exr::math::Vec2(window.x0 as i32, window.y0 as i32),
        exr::math::Vec2(window.width() as usize, window.height() as usize),
    );
    if data != expected {
        let msg = format!("its data window does not match its chunks' pixels {window}: the file is damaged");
        return Err(Error::invalid(path, msg));
    }
    Ok(header)
}

fn parse_header(path: &Path, text: &str) -> Result<PartHeader> {
    PartHeader::from_text(text).map_err(|e| Error::invalid(path, format!("bad raystreamPart header: {e}")))
}

/// Reads the part file `path`: header and film. Errors name the file; a file whose sample counts disagree with
/// its chunk list is refused as damaged.
pub fn read_part(path: &Path) -> crate::Result<Part> {
    use exr::prelude::*;
    let header = read_header(path)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| crate::Error::invalid(path, format!("is not a readable OpenEXR file: {e}")))?;
    let layer = &image.layer_data;
    let channel = |name: &str| -> crate::Result<&[u32]> {
        match layer.channel_data.list.iter().find(|c| c.name == *name).map(|c| &c.sample_data) {
            Some(FlatSamples::U32(v)) => Ok(v),
            Some(_) => Err(crate::Error::invalid(path, format!("its channel {name} is not of type uint"))),
            None => Err(crate::Error::invalid(path, format!("it has no channel {name}"))),
        }
    };
    let counts = channel("count")?.to_vec();
    let mut words = Vec::new();
    for [hi, lo] in SUM_CHANNELS {
        words.push((channel(hi)?, channel(lo)?));
    }
    let window = header.window();
    let sums: Vec<[u64; 3]> = (0..window.area())
        .map(|i| [0, 1, 2].map(|c| (u64::from(words[c].0[i]) << 32) | u64::from(words[c].1[i])))
        .collect();
    // Every pixel must have exactly the samples its chunks give it, or the sums cannot be trusted either.
    let mut expected = vec![0u32; window.area()];
    for chunk in &header.chunks {
        let r = chunk.region;
        for y in r.y0..r.y1 {
            let row = (y - window.y0) as usize * window.width() as usize;
            for n in &mut expected[row + (r.x0 - window.x0) as usize..row + (r.x1 - window.x0) as usize] {
                *n = n.saturating_add(chunk.samples.len());
            }
        }
    }
    if let Some(i) = (0..window.area()).find(|&i| counts.get(i) != Some(&expected[i])) {
        let (x, y) = (window.x0 + i as u32 % window.width(), window.y0 + i as u32 / window.width());
        let found = counts.get(i).map_or("no".to_string(), u32::to_string);
        let msg =
            format!("pixel {x},{y} has {found} samples where its chunks give {}: the file is damaged", expected[i]);
        return Err(crate::Error::invalid(path, msg));
    }
    let sums = FilmSums::from_parts(header.width, header.height, window, sums, counts);
    Ok(Part { header, sums })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::split::SampleRange;

    #[test]
    fn the_scene_hash_sees_every_change_to_the_image_and_nothing_else() {
        let scene = crate::scene::default_scene();
        let hash = scene_hash(&scene);
        let changed = |edit: &dyn Fn(&mut Scene)| {
            let mut s = scene.clone();
            edit(&mut s);
            scene_hash(&s)
        };
        // One ulp on one vertex, a material, a light, the camera, the background.
        assert_ne!(
            changed(&|s| s.geometry.positions[7].x = f32::from_bits(s.geometry.positions[7].x.to_bits() + 1)),
            hash
        );
        assert_ne!(changed(&|s| s.geometry.indices.swap(0, 1)), hash);
        assert_ne!(changed(&|s| s.geometry.normals.push(glam::Vec3::Y)), hash);
        assert_ne!(changed(&|s| s.geometry.material_of[3] = (s.geometry.material_of[3] + 1) % 2), hash);
        assert_ne!(changed(&|s| s.materials[0].name.push('x')), hash);
        assert_ne!(
            changed(&|s| {
                if let crate::scene::Light::Point(p) = &mut s.lights[0] {
                    p.intensity *= 2.0;
                }
            }),
            hash
        );
        assert_ne!(changed(&|s| s.camera.fov_y += 1.0), hash);
        assert_ne!(changed(&|s| s.background.x += 0.5), hash);
        // The image and tree settings are compared on their own; warnings change nothing.
        assert_eq!(changed(&|s| s.image.spp = 9), hash);
        assert_eq!(changed(&|s| s.tree.max_depth = 3), hash);
        assert_eq!(changed(&|s| s.warnings.push("x".into())), hash);
    }

    #[test]
    fn headers_round_trip_and_bad_ones_say_what_is_wrong() {
        let scene = crate::scene::default_scene();
        let chunk = Chunk { region: Region::full(64, 48), samples: SampleRange::all(1) };
        let mut scene = scene;
        (scene.image.width, scene.image.height) = (64, 48);
        let header = PartHeader::new(&scene, &RenderOptions::default(), vec![chunk]);
        let text = header.to_text();
        assert_eq!(PartHeader::from_text(&text), Ok(header.clone()));
        let bad = |from: &str, to: &str| PartHeader::from_text(&text.replace(from, to)).unwrap_err();
        assert_eq!(
            bad("format raystream-part 1", "format raystream-part 2"),
            "its format is 'raystream-part 2'; this raystream reads 'raystream-part 1'"
        );
        assert_eq!(bad("spp 1\n", ""), "it has no 'spp' line");
        assert_eq!(bad("spp 1\n", "spp 1\nspp 2\n"), "'spp' is given twice");
        assert_eq!(bad("spp 1\n", "spp one\n"), "spp 'one' is not a whole number");
        assert_eq!(bad("spp 1\n", "spp 1\nframe 3\n"), "it has an unknown 'frame' line");
        assert_eq!(
            bad("fixed-scale 268435456", "fixed-scale 65536"),
            "its fixed-point scale is 65536; this raystream's is 268435456"
        );
        assert_eq!(
            bad("chunk 0,0,64,48 0..1", "chunk 0,0,65,48 0..1"),
            "its chunk pixels 0,0,65,48 samples 0..1 reaches outside the 64x48 image at 1 spp"
        );
        assert_eq!(bad("chunk 0,0,64,48 0..1\n", ""), "it lists no chunk");
        assert_eq!(bad("chunk 0,0,64,48 0..1", "chunk 0,0,64,48"), "chunk '0,0,64,48' is not 'x0,y0,x1,y1 A..B'");
    }
}
