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

    /// A `width` x `height` shape, if it fits the kernels ([`crate::ray::MAX_PACKET`] rays at most).
    pub fn new(width: u32, height: u32) -> Option<PacketShape> {
        let ok = width >= 1 && height >= 1 && (width * height) as usize <= crate::ray::MAX_PACKET;
        ok.then_some(PacketShape { width, height })
    }

    /// Rays per full packet.
    pub fn rays(self) -> usize {
        (self.width * self.height) as usize
    }
}

impl std::str::FromStr for PacketShape {
    type Err = String;

    /// Parses `WxH`, e.g. `8x8`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("packet size '{s}' is not WxH with W*H at most {}", crate::ray::MAX_PACKET);
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let (w, h) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
        PacketShape::new(w, h).ok_or_else(bad)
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
