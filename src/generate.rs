//! Stage 1, generate: camera rays for one tile and one sample index, laid out packet by packet.

use bumpalo::collections::Vec as BVec;
use glam::Vec3;

use crate::film::Tile;
use crate::rng::{Dimension, PathKey, Sampler};
use crate::scene::motion::CameraMotion;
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

/// What one camera-ray packet holds: the paper's two ways to fill a packet under distribution ray tracing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PacketLayout {
    /// A `WxH` block of pixels at one sample each (the default): packets of neighbouring pixels, one pass over the
    /// tile per sample index.
    #[default]
    Pixels,
    /// One pixel's samples (up to `W * H` of them per packet): Boulos et al.'s Table 3, where 4, 16 and 64 spp are
    /// traced as 2x2, 4x4 and 8x8 packets "equivalent to 1 pixel".
    Samples,
}

impl PacketLayout {
    /// Both layouts.
    pub const ALL: [PacketLayout; 2] = [PacketLayout::Pixels, PacketLayout::Samples];

    /// The name the CLI takes and reports print.
    pub fn name(self) -> &'static str {
        match self {
            PacketLayout::Pixels => "pixels",
            PacketLayout::Samples => "samples",
        }
    }
}

impl std::str::FromStr for PacketLayout {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PacketLayout::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("unknown packet layout '{s}' (expected pixels or samples)"))
    }
}

impl std::fmt::Display for PacketLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The camera's orthonormal frame, image-plane extent and lens, set up once per render.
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
    lens_radius: f32,
    focus_distance: f32,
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
        let lens_radius = if camera.aperture > 0.0 { camera.aperture * 0.5 } else { 0.0 };
        CameraFrame {
            eye: camera.eye,
            forward,
            right,
            up,
            half_width,
            half_height,
            width,
            height,
            lens_radius,
            focus_distance: camera.focus_distance,
        }
    }

    /// The normalised direction through image position `(x, y)` in pixels (continuous, top-left origin).
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3 {
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.half_width;
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.half_height;
        (self.forward + sx * self.right + sy * self.up).normalize()
    }

    /// True when the camera has a lens (depth of field); false for a pinhole, whose rays all start at the eye.
    pub fn has_lens(&self) -> bool {
        self.lens_radius > 0.0
    }

    /// The thin-lens ray for the pinhole direction `d` (unit) and the lens sample `(u, v)`: from a point of the
    /// lens disc through the point where `d` meets the plane of focus (pbrt's `PerspectiveCamera`).
    #[inline]
    pub fn thin_lens(&self, d: Vec3, u: f32, v: f32) -> (Vec3, Vec3) {
        let focus = self.eye + d * (self.focus_distance / d.dot(self.forward));
        let [lx, ly] = concentric_disk(u, v);
        let origin = self.eye + self.lens_radius * (lx * self.right + ly * self.up);
        (origin, (focus - origin).normalize())
    }
}

/// Where a render's camera rays come from: the camera frame, the sampler key of the scene's frame
/// ([`PathKey::frame_root`]), and for motion blur the shutter each camera ray draws its time from
/// ([`Dimension::Time`]), with the camera over it when the camera moves (interpolated at each camera ray's time).
#[derive(Clone, Debug)]
pub struct CameraView {
    frame: CameraFrame,
    root: PathKey,
    /// The shutter `(open, close)` when camera rays draw a time.
    shutter: Option<(f32, f32)>,
    /// The camera over the shutter, when it moves.
    blur: Option<(CameraMotion, Camera)>,
    /// The time of camera rays that draw none.
    time: f32,
}

impl CameraView {
    /// A still camera, keyed as a still: the camera of every render before animations.
    pub fn still(frame: CameraFrame) -> CameraView {
        CameraView { frame, root: PathKey::ROOT, shutter: None, blur: None, time: 0.0 }
    }

    /// The view of `scene` at `width` x `height`: its camera frame, its frame's key, and when `blur` (the plan's
    /// `motion_blur`: something moves over an open shutter) the shutter and the camera's motion over it.
    pub fn new(scene: &crate::scene::Scene, width: u32, height: u32, blur: bool) -> CameraView {
        let moving = scene.camera_motion.clone().filter(|m| blur && m.blurs());
        CameraView {
            frame: CameraFrame::new(&scene.camera, width, height),
            root: PathKey::frame_root(scene.frame),
            shutter: scene.shutter_interval().filter(|_| blur),
            blur: moving.map(|m| (m, scene.camera.clone())),
            time: scene.frame.map_or(0.0, |f| f as f32),
        }
    }

    /// The camera frame at the frame's time (for a blurred camera, at the time the scene's camera was posed).
    pub fn frame(&self) -> &CameraFrame {
        &self.frame
    }

    /// True when every camera ray samples a time.
    pub fn blurs(&self) -> bool {
        self.shutter.is_some()
    }

    /// The time at `u` in `[0, 1)` of the shutter interval, and the camera frame then.
    #[inline]
    fn at(&self, u: f32) -> (CameraFrame, f32) {
        let Some((open, close)) = self.shutter else { return (self.frame, self.time) };
        let t = open + (close - open) * u;
        match &self.blur {
            Some((motion, base)) => {
                (CameraFrame::new(&motion.camera_at(t, base), self.frame.width, self.frame.height), t)
            }
            None => (self.frame, t),
        }
    }
}

/// Shirley and Chiu's concentric map from `[0, 1)^2` to the unit disc: area-preserving, and it keeps strata
/// compact (pbrt's `SampleUniformDiskConcentric`).
#[inline]
pub fn concentric_disk(u: f32, v: f32) -> [f32; 2] {
    let (x, y) = (2.0 * u - 1.0, 2.0 * v - 1.0);
    if x == 0.0 && y == 0.0 {
        return [0.0, 0.0];
    }
    let (r, theta) = if x.abs() > y.abs() {
        (x, std::f32::consts::FRAC_PI_4 * (y / x))
    } else {
        (y, std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (x / y))
    };
    [r * theta.cos(), r * theta.sin()]
}

/// The camera rays of one tile and sample range, cut into batches of whole packets.
///
/// Every ray is a pure function of its pixel and sample index: through the pixel centre at one sample per pixel,
/// else at a stratified sub-pixel position ([`Dimension::PixelJitter`]); from the eye for a pinhole, else from a
/// stratified lens point ([`Dimension::Lens`]); with camera motion blur, from the camera at a stratified time of the
/// shutter ([`Dimension::Time`]). Its path key is the frame's root key ([`PathKey::frame_root`], [`PathKey::ROOT`]
/// for a still). The layout and the batch size change which rays travel together, never a ray.
pub struct CameraBatches {
    tile: Tile,
    samples: std::ops::Range<u32>,
    spp: u32,
    layout: PacketLayout,
    shape: PacketShape,
    batch: usize,
    sampler: Sampler,
    /// Pixels layout: the sample index and the next block (row-major over the tile's blocks).
    /// Samples layout: the next pixel (row-major over the tile) and the next sample index.
    cursor: (u32, u32),
}

impl CameraBatches {
    /// Batches of at most `batch` rays (at least one packet's worth) for samples `samples` (of `spp` per pixel)
    /// of every pixel of `tile`, in packets of `shape` laid out as `layout`.
    pub fn new(
        tile: Tile,
        samples: std::ops::Range<u32>,
        spp: u32,
        layout: PacketLayout,
        shape: PacketShape,
        batch: usize,
    ) -> Self {
        let start = match layout {
            PacketLayout::Pixels => (samples.start, 0),
            PacketLayout::Samples => (0, samples.start),
        };
        CameraBatches {
            tile,
            samples,
            spp,
            layout,
            shape,
            batch: batch.max(shape.rays()),
            sampler: Sampler::default(),
            cursor: start,
        }
    }

    /// The same batches with sub-pixel and lens positions from `sampler` (the default is Owen-scrambled Sobol').
    pub fn with_sampler(self, sampler: Sampler) -> Self {
        CameraBatches { sampler, ..self }
    }

    /// Fills `rays` and `packets` (cleared first) with the next batch; false when every ray has been generated.
    pub fn next_batch(&mut self, view: &CameraView, rays: &mut RayStream<'_>, packets: &mut BVec<'_, Packet>) -> bool {
        rays.clear();
        packets.clear();
        match (view.frame.has_lens(), view.blurs()) {
            (true, true) => self.fill::<true, true>(view, rays, packets),
            (true, false) => self.fill::<true, false>(view, rays, packets),
            (false, true) => self.fill::<false, true>(view, rays, packets),
            (false, false) => self.fill::<false, false>(view, rays, packets),
        }
        !rays.is_empty()
    }

    fn fill<const LENS: bool, const TIME: bool>(
        &mut self,
        view: &CameraView,
        rays: &mut RayStream<'_>,
        packets: &mut BVec<'_, Packet>,
    ) {
        let (tile, shape) = (self.tile, self.shape);
        match self.layout {
            PacketLayout::Pixels => {
                let (cols, rows) = (tile.width.div_ceil(shape.width), tile.height.div_ceil(shape.height));
                while self.cursor.0 < self.samples.end {
                    let (sample, block) = self.cursor;
                    let (bx, by) = ((block % cols) * shape.width, (block / cols) * shape.height);
                    let (w, h) = (shape.width.min(tile.width - bx), shape.height.min(tile.height - by));
                    if rays.len() + (w * h) as usize > self.batch {
                        return;
                    }
                    let (start, packet) = (rays.len() as u32, packets.len() as u32);
                    rays.append_with((w * h) as usize, |rays| {
                        for y in tile.y0 + by..tile.y0 + by + h {
                            for x in tile.x0 + bx..tile.x0 + bx + w {
                                rays.push(self.ray::<LENS, TIME>(view, x, y, sample, packet));
                            }
                        }
                    });
                    packets.push(Packet { start, len: rays.len() as u32 - start });
                    self.cursor = if block + 1 == cols * rows { (sample + 1, 0) } else { (sample, block + 1) };
                }
            }
            PacketLayout::Samples => {
                let per_packet = shape.rays() as u32;
                while self.cursor.0 < tile.width * tile.height && !self.samples.is_empty() {
                    let (pixel, first) = self.cursor;
                    let n = per_packet.min(self.samples.end - first);
                    if rays.len() + n as usize > self.batch {
                        return;
                    }
                    let (x, y) = (tile.x0 + pixel % tile.width, tile.y0 + pixel / tile.width);
                    let (start, packet) = (rays.len() as u32, packets.len() as u32);
                    rays.append_with(n as usize, |rays| {
                        for sample in first..first + n {
                            rays.push(self.ray::<LENS, TIME>(view, x, y, sample, packet));
                        }
                    });
                    packets.push(Packet { start, len: n });
                    self.cursor = if first + n == self.samples.end {
                        (pixel + 1, self.samples.start)
                    } else {
                        (pixel, first + n)
                    };
                }
            }
        }
    }

    /// A camera ray's values of `dimension`: one per pixel sample, `spp` in all.
    #[inline]
    fn sample_2d(&self, pixel: u32, sample: u32, root: PathKey, dimension: Dimension) -> (f32, f32) {
        self.sampler.sample_2d(pixel, sample, self.spp, root, dimension)
    }

    #[inline]
    fn ray<const LENS: bool, const TIME: bool>(
        &self,
        view: &CameraView,
        x: u32,
        y: u32,
        sample: u32,
        run: u32,
    ) -> RayRecord {
        let root = view.root;
        let pixel = y * view.frame.width + x;
        // The ray's time and the camera then; only a render with motion blur draws one.
        let (moved, time);
        let frame = if TIME {
            (moved, time) = view.at(self.sample_2d(pixel, sample, root, Dimension::Time).0);
            &moved
        } else {
            time = view.time;
            &view.frame
        };
        let (jx, jy) =
            if self.spp <= 1 { (0.5, 0.5) } else { self.sample_2d(pixel, sample, root, Dimension::PixelJitter) };
        let d = frame.direction(x as f32 + jx, y as f32 + jy);
        let (origin, direction) = if LENS {
            let (u, v) = self.sample_2d(pixel, sample, root, Dimension::Lens);
            frame.thin_lens(d, u, v)
        } else {
            (frame.eye, d)
        };
        RayRecord {
            origin,
            direction,
            tnear: 0.0,
            tfar: f32::INFINITY,
            weight: Vec3::ONE,
            pixel,
            sample,
            depth: 0,
            kind: RayType::Primary,
            medium: MediumStack::VACUUM,
            run,
            key: root,
            lobe_pdf: 0.0,
            time,
        }
    }
}

/// Generates the camera rays of `sample` for every pixel of `tile` into `rays` (cleared first), one
/// `shape`-sized pixel block after another, and records each block as a packet: the one-batch case of
/// [`CameraBatches`] in the pixels layout, for callers that want one sample's rays at once.
pub fn camera_rays(
    frame: &CameraView,
    tile: Tile,
    sample: u32,
    spp: u32,
    shape: PacketShape,
    rays: &mut RayStream<'_>,
    packets: &mut BVec<'_, Packet>,
) {
    let mut batches = CameraBatches::new(tile, sample..sample + 1, spp, PacketLayout::Pixels, shape, usize::MAX);
    batches.next_batch(frame, rays, packets);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::sample_2d;
    use bumpalo::Bump;

    fn camera(aperture: f32, focus_distance: f32) -> Camera {
        Camera {
            eye: Vec3::new(0.5, 1.0, 3.0),
            look_at: Vec3::new(0.0, 0.8, -1.0),
            up: Vec3::Y,
            fov_y: 40.0,
            aperture,
            focus_distance,
        }
    }

    /// Every thin-lens ray passes through the point where its pinhole ray meets the plane of focus, starts inside
    /// the lens disc, and at depth `z` lies within the blur radius `r |1 - z / z_f|` of the pinhole ray, reaching it:
    /// the circle of confusion `r |z - z_f| / z` seen on the plane of focus.
    #[test]
    fn thin_lens_rays_meet_at_the_plane_of_focus_and_spread_by_the_circle_of_confusion() {
        let (aperture, z_f) = (0.2f32, 4.0f32);
        let frame = CameraFrame::new(&camera(aperture, z_f), 64, 48);
        assert!(frame.has_lens() && !CameraFrame::new(&camera(0.0, z_f), 64, 48).has_lens());
        let r = aperture / 2.0;
        for (x, y) in [(32.0, 24.0), (3.5, 40.25), (60.0, 2.0)] {
            let d = frame.direction(x, y);
            let focus = frame.eye + d * (z_f / d.dot(frame.forward));
            let mut widest = [0.0f32; 2];
            for i in 0..1024 {
                let (u, v) = sample_2d(7, i, PathKey::ROOT, Dimension::Lens);
                let (o, dir) = frame.thin_lens(d, u, v);
                assert!((dir.length() - 1.0).abs() < 1e-5);
                let offset = o - frame.eye;
                assert!(offset.dot(frame.forward).abs() < 1e-6 && offset.length() <= r * (1.0 + 1e-5), "{offset}");
                // Through the focus point: the distance from it to the ray's line.
                let to_focus = focus - o;
                let miss = (to_focus - dir * to_focus.dot(dir)).length();
                assert!(miss < 2e-5 * to_focus.length(), "pixel ({x}, {y}): misses the focus point by {miss}");
                for (k, z) in [1.0f32, 10.0].into_iter().enumerate() {
                    let at = o + dir * ((z - offset.dot(frame.forward)) / dir.dot(frame.forward));
                    let pinhole = frame.eye + d * (z / d.dot(frame.forward));
                    // Measured in the plane perpendicular to the view axis.
                    let spread = (at - pinhole).length();
                    widest[k] = widest[k].max(spread);
                    assert!(spread <= r * (1.0 - z / z_f).abs() * 1.001 + 1e-5, "z {z}: {spread}");
                }
            }
            for (k, z) in [1.0f32, 10.0].into_iter().enumerate() {
                let blur = r * (1.0 - z / z_f).abs();
                assert!(widest[k] > 0.97 * blur, "z {z}: the widest ray spreads {} of {blur}", widest[k]);
            }
        }
    }

    #[test]
    fn the_concentric_map_is_uniform_over_the_disc() {
        let n = 1 << 14;
        // Rings of equal area hold equal numbers of points; so do the four quadrants.
        let (mut rings, mut quadrants) = ([0u32; 4], [0u32; 4]);
        for i in 0..n {
            let (u, v) = sample_2d(1, i, PathKey::ROOT, Dimension::Lens);
            let [x, y] = concentric_disk(u, v);
            let r2 = x * x + y * y;
            assert!(r2 <= 1.0 + 1e-6);
            rings[((r2 * 4.0) as usize).min(3)] += 1;
            quadrants[usize::from(x < 0.0) * 2 + usize::from(y < 0.0)] += 1;
        }
        for c in rings.iter().chain(&quadrants) {
            assert!((f64::from(*c) - f64::from(n) / 4.0).abs() < 0.01 * f64::from(n) / 4.0, "{rings:?} {quadrants:?}");
        }
        assert_eq!(concentric_disk(0.5, 0.5), [0.0, 0.0]);
    }

    fn all_rays(layout: PacketLayout, samples: std::ops::Range<u32>, batch: usize, aperture: f32) -> Vec<RayRecord> {
        let arena = Bump::new();
        let frame = CameraView::still(CameraFrame::new(&camera(aperture, 3.0), 20, 12));
        let tile = Tile { x0: 4, y0: 2, width: 13, height: 7 };
        let shape = PacketShape::new(4, 2).unwrap();
        let mut batches = CameraBatches::new(tile, samples.clone(), 16, layout, shape, batch);
        let (mut rays, mut packets) = (RayStream::with_capacity_in(batch, &arena), BVec::new_in(&arena));
        let mut out = Vec::new();
        while batches.next_batch(&frame, &mut rays, &mut packets) {
            assert!(rays.len() <= batch.max(8));
            let covered: u32 = packets.iter().map(|p| p.len).sum();
            assert_eq!(covered as usize, rays.len());
            for p in packets.iter() {
                assert!(p.len as usize <= shape.rays());
                let r = rays.get(p.start as usize);
                // A samples-layout packet is one pixel's; a pixels-layout packet one sample's.
                for i in p.range() {
                    match layout {
                        PacketLayout::Samples => assert_eq!(rays.pixel()[i], r.pixel),
                        PacketLayout::Pixels => assert_eq!(rays.sample()[i], r.sample),
                    }
                }
            }
            // The run key numbers the packet within its batch: the one field that is about grouping.
            out.extend((0..rays.len()).map(|i| RayRecord { run: 0, ..rays.get(i) }));
        }
        out.sort_by_key(|r| (r.pixel, r.sample));
        assert_eq!(out.len(), 13 * 7 * samples.len());
        out
    }

    /// A sample range `a..b` gives exactly the whole render's rays for those samples, in either layout and any
    /// batch size: nothing about a camera ray depends on what else is generated.
    #[test]
    fn camera_rays_are_the_same_whatever_the_layout_batch_or_sample_range() {
        for aperture in [0.0, 0.3] {
            let whole = all_rays(PacketLayout::Pixels, 0..16, 1024, aperture);
            assert!(whole == all_rays(PacketLayout::Samples, 0..16, 24, aperture), "layouts differ");
            assert!(whole == all_rays(PacketLayout::Pixels, 0..16, 9, aperture), "batch sizes differ");
            let part = all_rays(PacketLayout::Samples, 5..11, 64, aperture);
            let expected: Vec<RayRecord> = whole.iter().filter(|r| (5..11).contains(&r.sample)).copied().collect();
            assert!(part == expected, "a sample range differs from the whole render's samples");
            assert!(whole.iter().all(|r| (r.origin == camera(0.0, 1.0).eye) == (aperture == 0.0)));
        }
    }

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
