//! The film: per-pixel sums that come out the same whatever order contributions arrive in.
//!
//! Float addition is not associative, so summing contributions into a pixel in arrival order would make the image
//! depend on the policy, the packet size and the thread count. The film sums in fixed point instead: each
//! contribution is rounded once to a multiple of 2^-28 and added as an integer, and integer addition commutes.

use bumpalo::collections::Vec as BVec;
use bumpalo::Bump;
use glam::Vec3;

use crate::stream::RayStream;

/// Fixed-point scale of the film: contributions are rounded to multiples of `1 / FIXED_SCALE`.
///
/// 2^28 keeps 3.7e-9 absolute resolution and sums up to 6.8e10 per channel before saturating.
pub const FIXED_SCALE: f64 = (1u64 << 28) as f64;

/// A rectangle of pixels: `x0..x0+width`, `y0..y0+height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Tile {
    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Cuts a `width` x `height` image into tiles of at most `size` x `size`, row by row.
    pub fn grid(width: u32, height: u32, size: u32) -> Vec<Tile> {
        let size = size.max(1);
        let mut tiles = Vec::new();
        for y0 in (0..height).step_by(size as usize) {
            for x0 in (0..width).step_by(size as usize) {
                tiles.push(Tile { x0, y0, width: size.min(width - x0), height: size.min(height - y0) });
            }
        }
        tiles
    }
}

/// A tile's fixed-point sums, in the tile's arena.
pub struct TileFilm<'a> {
    tile: Tile,
    image_width: u32,
    sums: BVec<'a, [u64; 3]>,
    /// Contributions that were NaN, infinite or negative and were dropped (there should be none).
    pub rejected: u64,
}

impl<'a> TileFilm<'a> {
    /// A zeroed film for `tile` of an image `image_width` pixels wide.
    pub fn new_in(tile: Tile, image_width: u32, arena: &'a Bump) -> Self {
        let mut sums = BVec::with_capacity_in(tile.area(), arena);
        sums.resize(tile.area(), [0; 3]);
        TileFilm { tile, image_width, sums, rejected: 0 }
    }

    /// Adds `radiance` to the image pixel `pixel` (`y * width + x`, inside this tile).
    #[inline]
    pub fn add(&mut self, pixel: u32, radiance: Vec3) {
        let arr = radiance.to_array();
        if arr.iter().any(|c| !c.is_finite() || *c < 0.0) {
            self.rejected += 1;
            return;
        }
        let (x, y) = (pixel % self.image_width, pixel / self.image_width);
        let local = (y - self.tile.y0) as usize * self.tile.width as usize + (x - self.tile.x0) as usize;
        let sum = &mut self.sums[local];
        for (s, c) in sum.iter_mut().zip(arr) {
            *s = s.saturating_add((f64::from(c) * FIXED_SCALE).round() as u64);
        }
    }

    /// Adds what ray `i` of `rays` brings back to its pixel: the `radiance` arriving along it, weighted by the
    /// ray's throughput. The one place a ray's contribution is formed: the background a ray escapes to, the
    /// emission it meets, the light an unoccluded shadow ray carries (`Vec3::ONE`: its weight is the whole
    /// contribution).
    #[inline]
    pub fn add_ray(&mut self, rays: &RayStream<'_>, i: usize, radiance: Vec3) {
        self.add(rays.pixel()[i], rays.weight()[i] * radiance);
    }

    /// The tile's fixed-point sums, row-major; [`resolve_pixel`] turns one into linear RGB.
    pub fn sums(&self) -> &[[u64; 3]] {
        &self.sums
    }
}

/// A pixel's linear RGB: its fixed-point `sums` averaged over the `count` samples they hold (black with none).
///
/// This is the one division from film to image: a single render ([`crate::render`]) and a merge of parts
/// ([`crate::split`]) both resolve through it, so a merged image equals the single one bit for bit.
pub fn resolve_pixel(sums: &[u64; 3], count: u32) -> [f32; 3] {
    if count == 0 {
        return [0.0; 3];
    }
    let norm = 1.0 / (FIXED_SCALE * f64::from(count));
    sums.map(|c| (c as f64 * norm) as f32)
}

/// A rendered image: linear RGB floats, row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Three floats per pixel.
    pub rgb: Vec<f32>,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Image { width, height, rgb: vec![0.0; width as usize * height as usize * 3] }
    }

    /// Pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        let i = ((y * self.width + x) * 3) as usize;
        Vec3::new(self.rgb[i], self.rgb[i + 1], self.rgb[i + 2])
    }
}
