//! Stage 1, generate: camera rays for one tile and one sample index, laid out packet by packet.

use bumpalo::collections::Vec as BVec;
use glam::Vec3;

use crate::film::Tile;
use crate::rng::{sample_2d, Dimension};
use crate::scene::Camera;
use crate::stream::{MediumStack, Packet, RayRecord, RayStream, RayType};

/// The pixel block one primary packet covers: `width` x `height` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketShape {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

impl PacketShape {
    /// The shapes the CLI offers, from single rays to the paper's largest packets.
    pub const SQUARES: [PacketShape; 5] = [
        PacketShape { width: 1, height: 1 },
        PacketShape { width: 2, height: 2 },
        PacketShape { width: 4, height: 4 },
        PacketShape { width: 8, height: 8 },
        PacketShape { width: 16, height: 16 },
    ];

    /// A `width` x `height` shape, if both sides are at least 1 and it fits the kernels
    /// ([`crate::ray::MAX_PACKET`] rays at most). Any such shape is accepted, square or not: `16x16`, `32x8`, `3x5`.
    pub fn new(width: u32, height: u32) -> Option<PacketShape> {
        // In u64, so no pair of u32 sides can wrap around to a small product.
        let rays = u64::from(width) * u64::from(height);
        let ok = width >= 1 && height >= 1 && rays <= crate::ray::MAX_PACKET as u64;
        ok.then_some(PacketShape { width, height })
    }

    /// Rays per full packet. Computed without overflow, so a shape built field by field (bypassing
    /// [`PacketShape::new`]) is too large for the render's checks rather than wrapping to a small number.
    pub fn rays(self) -> usize {
        usize::try_from(u64::from(self.width) * u64::from(self.height)).unwrap_or(usize::MAX)
    }
}

impl std::str::FromStr for PacketShape {
    type Err = String;

    /// Parses `WxH` (or `WXH`), e.g. `8x8` or `32x8`: two whole numbers of at least 1 whose product is at most
    /// [`crate::ray::MAX_PACKET`]. The error says which rule the text breaks.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let max = crate::ray::MAX_PACKET;
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("'{s}' is not WxH, e.g. 8x8"))?;
        let side =
            |t: &str| t.trim().parse::<u32>().map_err(|_| format!("'{s}' is not WxH with whole numbers W and H"));
        let (w, h) = (side(w)?, side(h)?);
        PacketShape::new(w, h).ok_or_else(|| {
            if w == 0 || h == 0 {
                format!("{s} has a side of 0; W and H must be at least 1")
            } else {
                format!("{s} is {} rays, more than the {max} a packet holds", u64::from(w) * u64::from(h))
            }
        })
    }
}

impl std::fmt::Display for PacketShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// The camera's orthonormal frame and image-plane extent, set up once per render.
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    half_width: f32,
    half_height: f32,
    width: u32,
    height: u32,
}

impl CameraFrame {
    /// The frame for `camera` rendering a `width` x `height` image.
    pub fn new(camera: &Camera, width: u32, height: u32) -> Self {
        let forward = (camera.look_at - camera.eye).normalize_or(Vec3::NEG_Z);
        // An up vector parallel to the view direction leaves the roll undefined; pick any perpendicular one.
        let right = forward.cross(camera.up).try_normalize().unwrap_or_else(|| forward.any_orthonormal_vector());
        let up = right.cross(forward);
        let half_height = (camera.fov_y.to_radians() * 0.5).tan();
        let half_width = half_height * width as f32 / height as f32;
        CameraFrame { eye: camera.eye, forward, right, up, half_width, half_height, width, height }
    }

    /// The normalised direction through image position `(x, y)` in pixels (continuous, top-left origin).
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3 {
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.half_width;
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.half_height;
        (self.forward + sx * self.right + sy * self.up).normalize()
    }
}

/// Generates the camera rays of `sample` for every pixel of `tile` into `rays` (cleared first), one
/// `shape`-sized pixel block after another, and records each block as a packet.
///
/// With one sample per pixel the ray goes through the pixel centre; otherwise it is jittered, keyed by pixel and
/// sample.
pub fn camera_rays(
    frame: &CameraFrame,
    tile: Tile,
    sample: u32,
    spp: u32,
    shape: PacketShape,
    rays: &mut RayStream<'_>,
    packets: &mut BVec<'_, Packet>,
) {
    rays.clear();
    packets.clear();
    for by in (0..tile.height).step_by(shape.height as usize) {
        for bx in (0..tile.width).step_by(shape.width as usize) {
            let start = rays.len() as u32;
            for y in tile.y0 + by..tile.y0 + (by + shape.height).min(tile.height) {
                for x in tile.x0 + bx..tile.x0 + (bx + shape.width).min(tile.width) {
                    let pixel = y * frame.width + x;
                    let (jx, jy) =
                        if spp <= 1 { (0.5, 0.5) } else { sample_2d(pixel, sample, Dimension::PixelJitter, 0) };
                    rays.push(RayRecord {
                        origin: frame.eye,
                        direction: frame.direction(x as f32 + jx, y as f32 + jy),
                        tnear: 0.0,
                        tfar: f32::INFINITY,
                        weight: Vec3::ONE,
                        pixel,
                        sample,
                        depth: 0,
                        kind: RayType::Primary,
                        medium: MediumStack::VACUUM,
                        run: packets.len() as u32,
                    });
                }
            }
            packets.push(Packet { start, len: rays.len() as u32 - start });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::PacketShape;

    #[test]
    fn packet_shapes_parse_exactly_as_documented() {
        let ok = |s: &str, w, h| assert_eq!(s.parse::<PacketShape>(), Ok(PacketShape { width: w, height: h }), "{s}");
        ok("8x8", 8, 8);
        ok("16X16", 16, 16);
        ok("32x8", 32, 8);
        ok("3x5", 3, 5);
        ok("1x256", 1, 256);
        ok(" 2 x 2 ", 2, 2);
        let bad = |s: &str, msg: &str| assert_eq!(s.parse::<PacketShape>(), Err(msg.to_string()), "{s}");
        // 65536 * 65536 wraps a u32 product to 0; it must be refused, not accepted as an empty packet.
        bad("65536x65536", "65536x65536 is 4294967296 rays, more than the 256 a packet holds");
        bad(
            "4294967295x4294967295",
            "4294967295x4294967295 is 18446744065119617025 rays, more than the 256 a packet holds",
        );
        bad("17x16", "17x16 is 272 rays, more than the 256 a packet holds");
        bad("0x8", "0x8 has a side of 0; W and H must be at least 1");
        bad("8", "'8' is not WxH, e.g. 8x8");
        bad("8x-1", "'8x-1' is not WxH with whole numbers W and H");
        bad("4294967296x1", "'4294967296x1' is not WxH with whole numbers W and H");
        assert_eq!(PacketShape::new(65536, 65536), None);
        assert_eq!(PacketShape::new(u32::MAX, 2), None);
        assert_eq!(PacketShape { width: 65536, height: 65536 }.rays(), 1 << 32);
    }
}
