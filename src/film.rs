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

/// `c` (finite, not below 0) in units of `1 / FIXED_SCALE`, rounded half away from zero: exactly
/// `(f64::from(c) * FIXED_SCALE).round() as u64`, without `f64::round`, which the baseline x86-64 target (no
/// SSE4.1 `roundsd`) turns into a call of about 50 instructions, three per film contribution.
///
/// Why it is exact, with `v = c * FIXED_SCALE` (exact: a power-of-two scale of an `f32`): below 2^52, `v as i64` is
/// `trunc(v)` and converts back exactly, so `v - trunc(v)` is `v`'s exact fraction, and rounding half away from
/// zero adds 1 when it is at least 0.5. From 2^52 on, every `f64` is an integer, so `v` is its own rounding, and
/// `as u64` saturates from 2^64 on as `round() as u64` does. (The signed conversions are one instruction each on
/// x86-64; the unsigned ones are several.)
#[inline]
fn to_fixed(c: f32) -> u64 {
    const EVERY_F64_AN_INTEGER: f64 = (1u64 << 52) as f64;
    let v = f64::from(c) * FIXED_SCALE;
    if v < EVERY_F64_AN_INTEGER {
        let whole = v as i64;
        (whole + i64::from(v - whole as f64 >= 0.5)) as u64
    } else {
        v as u64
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
        if !radiance.is_finite() || radiance.cmplt(Vec3::ZERO).any() {
            self.rejected += 1;
            return;
        }
        let (x, y) = (pixel % self.image_width, pixel / self.image_width);
        let local = (y - self.tile.y0) as usize * self.tile.width as usize + (x - self.tile.x0) as usize;
        let sum = &mut self.sums[local];
        for (s, c) in sum.iter_mut().zip(radiance.to_array()) {
            *s = s.saturating_add(to_fixed(c));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The film's rounding is `f64::round`'s, bit for bit, on every kind of value a contribution can take:
    /// halves, values a hair either side of them, the `f64` integers past 2^53, and values past `u64::MAX`.
    #[test]
    fn fixed_point_rounding_is_round_half_away_from_zero() {
        let reference = |c: f32| (f64::from(c) * FIXED_SCALE).round() as u64;
        let half = (0.5 / FIXED_SCALE) as f32;
        let mut values = vec![0.0, -0.0, half, 3.0 * half, f32::MIN_POSITIVE, 1e-12, 1.0, 0.1, 1e7, 3.4e10, f32::MAX];
        for c in [half, 3.0 * half, 5.0 * half, 1.0, 2.5, 1e-6, 1.7e6, 3.0e7, 6.8e10, 1e20] {
            values.extend([c, f32::from_bits(c.to_bits() - 1), f32::from_bits(c.to_bits() + 1)]);
        }
        // A deterministic sweep over the bit patterns of finite non-negative floats.
        values.extend((0..200_000u32).map(|k| f32::from_bits(k.wrapping_mul(10_687) % 0x7f80_0000)));
        for c in values {
            assert_eq!(to_fixed(c), reference(c), "{c:e} ({:#x})", c.to_bits());
        }
        assert_eq!(to_fixed(f32::MAX), u64::MAX);
    }
}
