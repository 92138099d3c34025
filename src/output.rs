//! Writing images: linear float RGB as OpenEXR, or 8-bit sRGB as PNG, chosen by the file's extension.
//!
//! The image is encoded in memory and written to a temporary file beside the target, which is then renamed over
//! it, so a failure never leaves a partial file under the final name.

use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// An output image format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// OpenEXR, linear 32-bit float R, G and B channels (ZIP-compressed blocks of 16 scan lines, lossless).
    Exr,
    /// PNG, 8-bit RGB with the sRGB transfer curve (values clamped to [0, 1]).
    Png,
}

impl ImageFormat {
    /// The format for `path`'s extension (`.exr` or `.png`, any case); anything else is an error naming the file.
    pub fn from_path(path: &Path) -> Result<ImageFormat> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("exr") => Ok(ImageFormat::Exr),
            Some("png") => Ok(ImageFormat::Png),
            _ => Err(Error::invalid(path, "unknown image format: the file name must end in .exr or .png")),
        }
    }
}

/// Writes `rgb` (3 floats per pixel, linear, row-major, top row first) to `path` in the format its extension
/// names. Errors name the file.
pub fn write_image(path: &Path, width: u32, height: u32, rgb: &[f32]) -> Result<()> {
    let format = ImageFormat::from_path(path)?;
    let pixels = width as usize * height as usize;
    if pixels == 0 || rgb.len() != 3 * pixels {
        let msg = format!("cannot write a {width}x{height} image from {} values (3 per pixel)", rgb.len());
        return Err(Error::invalid(path, msg));
    }
    let bytes = match format {
        ImageFormat::Exr => encode_exr(width as usize, height as usize, rgb, |_| {}),
        ImageFormat::Png => encode_png(width, height, rgb),
    }
    .map_err(|msg| Error::invalid(path, msg))?;
    write_atomic(path, &bytes)
}

/// Writes `rgb` to `path` as [`write_image`] writes an EXR, with `annotate` adding to the header's attributes
/// first (for a partial merge, the note of what is missing). With `|_| {}` the bytes are `write_image`'s.
pub(crate) fn write_exr_with(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[f32],
    annotate: impl FnOnce(&mut exr::meta::header::LayerAttributes),
) -> Result<()> {
    if width as usize * height as usize * 3 != rgb.len() {
        return Err(Error::invalid(path, format!("cannot write a {width}x{height} image from {} values", rgb.len())));
    }
    let bytes = encode_exr(width as usize, height as usize, rgb, annotate).map_err(|msg| Error::invalid(path, msg))?;
    write_atomic(path, &bytes)
}

fn encode_exr(
    width: usize,
    height: usize,
    rgb: &[f32],
    annotate: impl FnOnce(&mut exr::meta::header::LayerAttributes),
) -> std::result::Result<Vec<u8>, String> {
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let i = 3 * (y * width + x);
        (rgb[i], rgb[i + 1], rgb[i + 2])
    });
    // Scan lines in increasing order, ZIP: the most widely readable layout (OpenEXR's tools, Blender, GIMP).
    let encoding = Encoding::SMALL_LOSSLESS;
    let mut image = Image::from_encoded_channels((width, height), encoding, channels);
    annotate(&mut image.layer_data.attributes);
    let mut out = Cursor::new(Vec::new());
    image.write().to_buffered(&mut out).map_err(|e| format!("encoding OpenEXR: {e}"))?;
    Ok(out.into_inner())
}

fn encode_png(width: u32, height: u32, rgb: &[f32]) -> std::result::Result<Vec<u8>, String> {
    let data: Vec<u8> = rgb.iter().map(|&c| srgb_8bit(c)).collect();
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = encoder.write_header().map_err(|e| format!("encoding PNG: {e}"))?;
    writer.write_image_data(&data).map_err(|e| format!("encoding PNG: {e}"))?;
    writer.finish().map_err(|e| format!("encoding PNG: {e}"))?;
    Ok(out)
}

/// Encodes a linear value with the sRGB transfer curve (IEC 61966-2-1), clamped to [0, 1] (NaN as 0) and rounded.
pub fn srgb_8bit(linear: f32) -> u8 {
    // Written out rather than `clamp` so that NaN (which fails `> 0`) becomes 0.
    let c = if linear > 0.0 { linear.min(1.0) } else { 0.0 };
    let encoded = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (encoded * 255.0).round() as u8
}

/// Writes `bytes` to `path` through a hidden temporary file in the same folder (`.NAME.PID.tmp`), synced and then
/// renamed into place, so a failed or interrupted run never leaves a partial file under the final name. Errors name
/// `path`, never the temporary. This is the one writer of every file raystream produces.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let temp = temp_path(path)?;
    let written = std::fs::File::create(&temp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    let renamed = written.and_then(|()| std::fs::rename(&temp, path));
    renamed.map_err(|e| {
        // Best effort: the temporary may not exist, and the original error is what the user needs.
        let _ = std::fs::remove_file(&temp);
        Error::io(path, e)
    })
}

/// Checks, before any work, that [`write_atomic`] can later write `path`: it names a file (not a folder) in an
/// existing folder where a file can be created. The check creates and removes the temporary file itself, so it
/// answers for permissions and read-only file systems too. An existing file at `path` is fine: it is replaced.
pub fn check_output_path(path: &Path) -> Result<()> {
    if path.is_dir() {
        return Err(Error::invalid(path, "is a folder; give a file name"));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(Error::invalid(path, format!("the folder {} does not exist", dir.display())));
    }
    let temp = temp_path(path)?;
    std::fs::OpenOptions::new().write(true).create_new(true).open(&temp).map_err(|e| Error::io(path, e))?;
    std::fs::remove_file(&temp).map_err(|e| Error::io(path, e))
}

/// `DIR/.NAME.PID.tmp`: hidden, in the target's own directory so the rename stays on one file system.
fn temp_path(path: &Path) -> Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| Error::invalid(path, "not a file name"))?;
    let mut temp = std::ffi::OsString::from(".");
    temp.push(name);
    temp.push(format!(".{}.tmp", std::process::id()));
    Ok(path.with_file_name(temp))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve() {
        assert_eq!(srgb_8bit(0.0), 0);
        assert_eq!(srgb_8bit(1.0), 255);
        assert_eq!(srgb_8bit(7.0), 255);
        assert_eq!(srgb_8bit(-1.0), 0);
        assert_eq!(srgb_8bit(f32::NAN), 0);
        assert_eq!(srgb_8bit(0.5), 188);
        assert_eq!(srgb_8bit(0.001), 3);
    }

    #[test]
    fn formats_by_extension() {
        assert_eq!(ImageFormat::from_path(Path::new("a.EXR")).unwrap(), ImageFormat::Exr);
        assert_eq!(ImageFormat::from_path(Path::new("dir/a.png")).unwrap(), ImageFormat::Png);
        let err = ImageFormat::from_path(Path::new("a.jpg")).unwrap_err().to_string();
        assert!(err.starts_with("a.jpg: "), "{err}");
        assert!(ImageFormat::from_path(Path::new("noext")).is_err());
    }
}

#[cfg(test)]
mod file_tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("raystream-output-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn gradient(w: usize, h: usize) -> Vec<f32> {
        (0..w * h).flat_map(|i| [(i % w) as f32 / w as f32, (i / w) as f32 / h as f32, 2.5]).collect()
    }

    #[test]
    fn exr_round_trips_linear_floats() {
        use exr::prelude::*;
        let path = temp_dir("exr").join("out.exr");
        // Several 16-line blocks, and a width that is no power of two.
        let rgb = gradient(37, 41);
        write_image(&path, 37, 41, &rgb).unwrap();
        let image = read_first_rgba_layer_from_file(
            &path,
            |size, _| (size, vec![[0f32; 3]; size.width() * size.height()]),
            |(size, px), pos, (r, g, b, _a): (f32, f32, f32, f32)| px[pos.y() * size.width() + pos.x()] = [r, g, b],
        )
        .unwrap();
        let (_, px) = image.layer_data.channel_data.pixels;
        assert_eq!(px.concat(), rgb);
        assert!(std::fs::read_dir(path.parent().unwrap()).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")));
    }

    #[test]
    fn png_is_srgb_8bit() {
        let path = temp_dir("png").join("out.png");
        write_image(&path, 2, 1, &[0.0, 0.5, 1.0, 0.2, 4.0, -1.0]).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height, info.color_type), (2, 1, png::ColorType::Rgb));
        assert_eq!(&buf[..6], &[0, 188, 255, srgb_8bit(0.2), 255, 0]);
    }

    #[test]
    fn failed_write_leaves_no_file() {
        let path = temp_dir("fail").join("missing-dir").join("out.png");
        let err = write_image(&path, 1, 1, &[0.0; 3]).unwrap_err().to_string();
        assert!(err.contains("out.png"), "{err}");
        assert!(!path.exists());
        let err = write_image(&path, 2, 2, &[0.0; 3]).unwrap_err().to_string();
        assert!(err.contains("out.png") && err.contains("2x2"), "{err}");
    }
}
