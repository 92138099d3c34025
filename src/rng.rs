//! Random numbers: keyed ones for rendering, and one sequential generator for tests, benches and examples.
//!
//! Rendering never draws from a stream. Every sample value is a pure function of (pixel, sample index, path key,
//! dimension), see [`sample_2d`]: the dimension names the use (sub-pixel position, lens, a light's point, a glossy
//! direction, ...), and the [`PathKey`] the ray it belongs to, a hash of the chain of child slots from the camera
//! ray down, which no policy can change. So the same scene gives the same image whatever the policy, packet size,
//! thread count, tile or sample range: rendering samples `4..8` gives exactly the samples `4..8` of a full render.
//!
//! Three samplers give the values ([`SamplerKind`], the scene's `sampler` key and `render --sampler`):
//!
//! - **`sobol`** (the default): Owen-scrambled Sobol' points (Burley, "Practical Hash-based Owen Scrambling", JCGT
//!   9(4) 2020), see [`sample_2d`]: for one (pixel, path key, dimension) the sample indices `0, 1, 2, ...` give the
//!   2-D Sobol' sequence, its index shuffled and its values scrambled by nested uniform (Owen) scrambling, seeded
//!   by a hash of the key. Any power-of-two run of indices from 0 is then stratified in every elementary interval,
//!   and different keys give statistically independent sequences ("padding"), so dimensions need no joint table.
//! - **`stratified`**: jittered strata with interleaved sampling (Keller and Heidrich, "Interleaved Sampling",
//!   EGWR 2001), see [`stratified_2d`]: one point per cell of a grid over the `count` values of the key, each
//!   pixel of a 4x4 tile in its own sub-cell of every cell, so the tile's 16 patterns together form a grid 16
//!   times finer and neighbouring pixels never share a pattern; every tile draws its own patterns.
//! - **`independent`**: uniform hash values, no stratification ([`independent_2d`]); the baseline the two others
//!   are measured against (docs/sampling.md).
//!
//! Where one ray sends `N` rays of one kind (several light samples, several glossy children), ray `j` of pixel
//! sample `s` takes index `s * N + j` of `spp * N` values, and all `spp * N` are stratified together.
//!
//! Split renders rely on this too ([`crate::split`]): a sample's values may depend on the pixel, the sample index,
//! the dimension, the path key, the scene and its total spp, and on nothing else: never on the chunk, tile or
//! sample range being rendered. Whoever changes any sample value changes [`SAMPLER`] too, so parts of the two
//! samplers refuse to merge.
//!
//! Test data (random triangle soups, ray sets for benchmarks and peer comparisons) is different: it is made once, in
//! order, on one thread, and only has to be the same on every run. [`Pcg32`] is that generator, so no test, bench or
//! example carries its own and none needs the `rand` crate.

use glam::Vec3;

use crate::stream::RayType;

/// The name of the default sampler as part files record it ([`SamplerKind::name`]).
pub const SAMPLER: &str = SamplerKind::Sobol.name();

/// Which sampler draws the render's random numbers: the scene's `sampler` key (`[image]`) and `render --sampler`.
/// docs/sampling.md measures the three.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SamplerKind {
    /// Owen-scrambled Sobol' points ([`sample_2d`]): the default, as the measurement favours it.
    #[default]
    Sobol,
    /// Jittered strata with interleaved sampling over 4x4 pixel tiles ([`stratified_2d`]).
    Stratified,
    /// Independent uniform values ([`independent_2d`]): the baseline.
    Independent,
}

impl SamplerKind {
    /// Every sampler, the default first.
    pub const ALL: [SamplerKind; 3] = [SamplerKind::Sobol, SamplerKind::Stratified, SamplerKind::Independent];

    /// The name a scene file or `--sampler` gives.
    pub const fn key(self) -> &'static str {
        match self {
            SamplerKind::Sobol => "sobol",
            SamplerKind::Stratified => "stratified",
            SamplerKind::Independent => "independent",
        }
    }

    /// The versioned name, recorded in every part file ([`crate::split::part`]), the render summary and the JSON
    /// statistics: parts merge only with parts of the same sampler. Change it with any change to the values the
    /// sampler gives.
    pub const fn name(self) -> &'static str {
        match self {
            SamplerKind::Sobol => "owen-sobol-1",
            SamplerKind::Stratified => "stratified-interleaved-2",
            SamplerKind::Independent => "independent-1",
        }
    }
}

impl std::fmt::Display for SamplerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

impl std::str::FromStr for SamplerKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        SamplerKind::ALL
            .into_iter()
            .find(|k| k.key() == s)
            .ok_or_else(|| format!("unknown sampler '{s}' (expected sobol, stratified or independent)"))
    }
}

/// The render's sampler: its kind and the image width, which places a pixel index in its interleaving tile.
///
/// It is `Copy` and tiny, so every stage holds its own; the kind is matched per value drawn, a branch that always
/// goes the same way in one render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sampler {
    kind: SamplerKind,
    width: u32,
}

impl Sampler {
    /// The sampler `kind` for an image `width` pixels wide (pixel `i` is at `(i % width, i / width)`).
    pub fn new(kind: SamplerKind, width: u32) -> Sampler {
        Sampler { kind, width: width.max(1) }
    }

    /// Which sampler this is.
    pub fn kind(&self) -> SamplerKind {
        self.kind
    }

    /// Two values in `[0, 1)` for `dimension` of the ray with path key `path` in `pixel`, at `index` of the
    /// `count` values that key draws in the whole render: the pixel sample of `spp`, or `sample * N + j` of
    /// `spp * N` for ray `j` of `N` of a kind (module notes). `count` is the whole render's, never a chunk's, so
    /// split renders stay exact.
    #[inline]
    pub fn sample_2d(&self, pixel: u32, index: u32, count: u32, path: PathKey, dimension: Dimension) -> (f32, f32) {
        match self.kind {
            SamplerKind::Sobol => sample_2d(pixel, index, path, dimension),
            SamplerKind::Stratified => {
                let width = self.width.max(1);
                stratified_2d(pixel % width, pixel / width, pixel, index, count, path, dimension)
            }
            SamplerKind::Independent => independent_2d(pixel, index, path, dimension),
        }
    }
}

/// A named use of random numbers at one ray: with the ray's [`PathKey`] it selects one independent sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dimension {
    /// Sub-pixel position of a camera ray (two values).
    PixelJitter,
    /// Position on the lens, for depth of field (two values).
    Lens,
    /// Time within the shutter interval, for camera motion blur (one value used).
    Time,
    /// A point on area light `l` (two values; the first also picks the triangle).
    Light(u32),
    /// Direction of a glossy reflection or microfacet normal of a rough dielectric (two values).
    Bounce,
}

impl Dimension {
    /// A distinct number per dimension (lights after the fixed ones).
    #[inline]
    fn id(self) -> u64 {
        match self {
            Dimension::PixelJitter => 1,
            Dimension::Lens => 2,
            Dimension::Time => 3,
            Dimension::Bounce => 4,
            Dimension::Light(l) => 16 + u64::from(l),
        }
    }
}

/// A ray's place in its ray tree: the camera ray has [`PathKey::ROOT`], and every child the key of its parent hashed
/// with its slot ([`PathKey::child`]). Two children of one ray never share a key, whatever their depth, so they draw
/// different samples; the key is set when a ray is spawned and no policy can change it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PathKey(u64);

impl PathKey {
    /// The key of every camera ray (the digits of pi, so that it is no special value of the hash).
    pub const ROOT: PathKey = PathKey(0x243f_6a88_85a3_08d3);

    /// The camera rays' key in frame `frame` of an animation, so that noise does not repeat from frame to frame.
    /// A still (no frame) keeps [`PathKey::ROOT`], and so renders exactly as before animations existed.
    #[inline]
    pub fn frame_root(frame: Option<u32>) -> PathKey {
        match frame {
            None => PathKey::ROOT,
            // Hashed as a child of a slot no ray type uses (kind 0xFF), so no frame's key is a ray's key.
            Some(f) => PathKey(mix64(PathKey::ROOT.0 ^ mix64((0xFFu64 << 32 | u64::from(f)).wrapping_add(1)))),
        }
    }

    /// The key of this ray's child of type `kind` in slot `index` (the light and sample number of a shadow ray, the
    /// child number of a glossy ray, 0 for the one reflection or refraction of a mirror or smooth glass).
    ///
    /// For one parent, distinct `(kind, index)` give distinct keys: the slot is packed into 64 bits without loss,
    /// and the key is a bijection of it.
    #[inline]
    pub fn child(self, kind: RayType, index: u32) -> PathKey {
        let slot = (u64::from(kind as u8) << 32) | u64::from(index);
        PathKey(mix64(self.0 ^ mix64(slot.wrapping_add(1))))
    }

    /// The key's bits.
    pub fn bits(self) -> u64 {
        self.0
    }
}

/// A 64-bit to 64-bit mixing function: SplitMix64's output finaliser (Stafford's "Mix13" constants), a
/// bijection in which every input bit affects every output bit.
#[inline]
fn mix64(mut x: u64) -> u64 {
    x ^= x >> 30;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Nested uniform (Owen) scrambling of the 32 bits of `x` read as a binary fraction: each bit is flipped by a
/// function of the seed and of the bits above it only. The hash is Vegdahl's improvement of Laine and Karras's
/// (pbrt-v4's `FastOwenScrambler`), applied to the reversed bits.
#[inline]
fn owen_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v ^= v.wrapping_mul(0x3d20_adea);
    v = v.wrapping_add(seed);
    v = v.wrapping_mul((seed >> 16) | 1);
    v ^= v.wrapping_mul(0x0552_6c56);
    v ^= v.wrapping_mul(0x53a2_2864);
    v.reverse_bits()
}

/// Sobol' dimensions 0 and 1 of point `index`, as 32-bit binary fractions. Dimension 0 is the van der Corput
/// sequence (the bits reversed); dimension 1 has the direction numbers of the primitive polynomial `x + 1`,
/// `v_0 = 1/2` and `v_k = v_{k-1} xor v_{k-1} / 2`.
#[inline]
fn sobol_2d(index: u32) -> (u32, u32) {
    let (mut y, mut v, mut i) = (0u32, 1u32 << 31, index);
    while i != 0 {
        if i & 1 == 1 {
            y ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    (index.reverse_bits(), y)
}

/// The top 24 bits of a binary fraction as an `f32` in `[0, 1)`: exact, so the result is strictly below 1.
#[inline]
fn unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Two values in `[0, 1)` for `dimension` of the ray with path key `path` in `pixel`, at Sobol' index `index` (the
/// pixel sample, or `sample * N + j` for ray `j` of `N` of a kind, see the module notes).
///
/// The key `(pixel, path, dimension)` is hashed into three seeds: one shuffles the index (an Owen scramble of the
/// index, which keeps every power-of-two run from 0 a stratified net), two scramble the point's coordinates.
#[inline]
pub fn sample_2d(pixel: u32, index: u32, path: PathKey, dimension: Dimension) -> (f32, f32) {
    let h = mix64(mix64(path.0 ^ (u64::from(pixel) << 20)) ^ dimension.id().wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let g = mix64(h ^ 0x6a09_e667_f3bc_c909);
    let (x, y) = sobol_2d(owen_scramble(index, h as u32));
    (unit(owen_scramble(x, (h >> 32) as u32)), unit(owen_scramble(y, g as u32)))
}

/// Independent uniform values for the same key: a plain hash, no stratification. The `independent` sampler, the
/// baseline for measuring what the stratified ones gain.
#[inline]
pub fn independent_2d(pixel: u32, index: u32, path: PathKey, dimension: Dimension) -> (f32, f32) {
    let h = mix64(mix64(path.0 ^ (u64::from(pixel) << 20)) ^ dimension.id().wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let h = mix64(h ^ u64::from(index).wrapping_mul(0xd6e8_feb8_6659_fd93));
    (unit((h >> 32) as u32), unit(h as u32))
}

/// Side of the interleaving tile of the `stratified` sampler: the pixels of each `TILE x TILE` block get distinct
/// stratifications, and every block draws its own.
pub const INTERLEAVE_TILE: u32 = 4;

/// The grid of the `stratified` sampler for `count` values: `(columns, rows)`, the squarest with
/// `columns * rows >= count` and `rows <= columns`, so a square `count` gets its `sqrt(count)` square grid and
/// any other count leaves fewer than `columns` cells empty.
pub fn strata_grid(count: u32) -> (u32, u32) {
    let count = count.max(1);
    let mut columns = (f64::from(count).sqrt() as u32).max(1);
    // The float root of a large count may be one off either way.
    while columns.saturating_mul(columns) > count {
        columns -= 1;
    }
    if columns * columns < count {
        columns += 1;
    }
    (columns, count.div_ceil(columns))
}

/// Element `i` of a pseudo-random permutation of `0..n` chosen by `seed`: a bijection of the `b`-bit integers
/// (`2^b >= n`, the smallest), applied again until the result falls below `n` ("cycle walking", which keeps it a
/// bijection of `0..n`); fewer than two walks on average. The bijection is an eight-round Feistel network on the
/// value's low and high bits, each round xoring one half with a hash of the other and the seed, so that
/// consecutive indices land far apart: a run of sample indices (a chunk of a split render) is then a random
/// subset of the strata, not a cluster of them.
#[inline]
fn permute(i: u32, n: u32, seed: u64) -> u32 {
    // Four rounds leave small permutations visibly non-uniform (element 0 of 5 lands on 0 or 1 a fifth more often
    // than on the others); eight do not.
    const ROUNDS: u64 = 8;
    if n <= 1 {
        return 0;
    }
    let bits = 32 - (n - 1).leading_zeros();
    let low_bits = bits / 2;
    let low_mask = (1u32 << low_bits) - 1;
    let high_mask = ((1u64 << (bits - low_bits)) - 1) as u32;
    let mut v = i;
    loop {
        let (mut low, mut high) = (v & low_mask, v >> low_bits);
        for round in 0..ROUNDS {
            let key = seed ^ round.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            if round % 2 == 0 {
                high ^= mix64(key ^ u64::from(low)) as u32 & high_mask;
            } else {
                low ^= mix64(key ^ u64::from(high)) as u32 & low_mask;
            }
        }
        v = (high << low_bits) | low;
        if v < n {
            return v;
        }
    }
}

/// The `stratified` sampler: two values in `[0, 1)` for `dimension` of the ray with key `path` in pixel `pixel`
/// at `(x, y)`, value `index` of the `count` its key draws in the render.
///
/// **Strata.** The `count` values of one pixel fall one per cell of the [`strata_grid`] (`sqrt(count)` square for
/// a square count), jittered inside it. Which cell value `index` takes is a permutation of `0..count` keyed by
/// the pixel, path and dimension, so two dimensions of one sample (sub-pixel position and lens, say) land in
/// unrelated cells and do not correlate. When `count` is not square, the `count` cells used are a random subset of
/// the grid's (a permutation keyed by the pattern): every value then falls in every cell with the same
/// probability, so the estimate stays unbiased.
///
/// **Interleaving** (Keller and Heidrich 2001). Each cell is cut into `INTERLEAVE_TILE^2` sub-cells, and the pixels
/// of one [`INTERLEAVE_TILE`]-square tile take distinct sub-cells of every cell (a permutation of the tile's
/// pixels keyed by the cell, the same in every tile): the tile's patterns are shifted copies of one grid that
/// together stratify a grid 16 times finer, and neighbouring pixels never share a pattern. Each tile draws its
/// own pattern (its coordinates are in the key): a repeated one, as in Keller and Heidrich's hardware setting,
/// would give the pixels at one place in their tiles one shared error, a visible pattern of period 4 in flat
/// regions (docs/sampling.md). Each pixel on its own is jittered sampling, one uniform point per cell (the
/// sub-cell its place takes in a cell is uniform over the tile's keys), so its estimate is unbiased by itself.
///
/// Indices at or past `count` (which the renderer never draws) start fresh patterns, one per `count` indices.
#[inline]
pub fn stratified_2d(
    x: u32,
    y: u32,
    pixel: u32,
    index: u32,
    count: u32,
    path: PathKey,
    dimension: Dimension,
) -> (f32, f32) {
    const T: u32 = INTERLEAVE_TILE;
    let count = count.max(1);
    let (epoch, i) = (index / count, index % count);
    // Keys: `tile` is shared by the 16 pixels of one tile (per path, dimension, count and epoch), `pattern` is one
    // pixel's place in it, `own` one pixel's sample order. The tile's coordinates are in `tile`: were they not,
    // every tile would repeat one realisation of the pattern, and the pixels at one place in their tiles would
    // share one error (in flat regions an error pattern of period 4: docs/sampling.md measures it).
    let tile_xy = u64::from(x / T) | u64::from(y / T) << 32;
    let tile = mix64(
        mix64(path.0 ^ dimension.id().wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ mix64(tile_xy.wrapping_add(0x3c6e_f372)))
            ^ (u64::from(count) | u64::from(epoch) << 32).wrapping_mul(0xd6e8_feb8_6659_fd93),
    );
    let place = (y % T) * T + x % T;
    let pattern = mix64(tile ^ u64::from(place + 1).wrapping_mul(0xbf58_476d_1ce4_e5b9));
    let own = mix64(tile ^ u64::from(pixel).wrapping_add(1).wrapping_mul(0x94d0_49bb_1331_11eb) ^ 0x5851_f42d);
    let (columns, rows) = strata_grid(count);
    let cells = columns * rows;
    let stratum = permute(i, count, own);
    let cell = if cells == count { stratum } else { permute(stratum, cells, pattern) };
    let sub = permute(place, T * T, mix64(tile ^ u64::from(cell).wrapping_add(0x6a09_e667)));
    let jitter = mix64(pattern ^ u64::from(cell).wrapping_mul(0x2545_f491_4f6c_dd1d));
    let (col, row) = (cell % columns, cell / columns);
    let u = (f64::from(col * T + sub % T) + f64::from(unit(jitter as u32))) / f64::from(columns * T);
    let v = (f64::from(row * T + sub / T) + f64::from(unit((jitter >> 32) as u32))) / f64::from(rows * T);
    (round_down(u), round_down(v))
}

/// `x` as the largest `f32` not above it: rounding to nearest could carry a point over its cell's upper edge (or
/// to 1).
#[inline]
fn round_down(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x {
        f.next_down()
    } else {
        f
    }
}

/// The RMSE of `kind`'s `spp`-sample estimates of two integrals over the unit square with known values, over
/// `pixels` pixels (a 64-wide image, each with its own path key): `[smooth, edge]`.
///
/// - *smooth*: the form factor of a unit-radiance 2x2 square light at height 1 above a point under its centre,
///   `cos * cos / (pi r^2)` per unit of light area sampled by area: exactly 0.554126 (drt-notes §4).
/// - *edge*: a pixel cut by the line `u + 0.37 v = 0.61`, the covered fraction: exactly 0.425.
///
/// docs/sampling.md tabulates it (`cargo run --release --example sampling`); the unit tests check its order.
pub fn analytic_rmse(kind: SamplerKind, spp: u32, pixels: u32) -> [f64; 2] {
    let smooth = |u: f32, v: f32| {
        let (x, z) = (2.0 * f64::from(u) - 1.0, 2.0 * f64::from(v) - 1.0);
        let r2 = x * x + z * z + 1.0;
        4.0 / (std::f64::consts::PI * r2 * r2)
    };
    let edge = |u: f32, v: f32| f64::from(u8::from(f64::from(u) + 0.37 * f64::from(v) < 0.61));
    // The line crosses v = 0 at u = 0.61 and v = 1 at u = 0.24: a trapezoid.
    let exact = [0.554126, (0.61 + 0.24) / 2.0];
    let sampler = Sampler::new(kind, 64);
    let mut sums = [0.0f64; 2];
    for p in 0..pixels {
        let key = PathKey::ROOT.child(RayType::AreaShadow, p);
        let mut means = [0.0f64; 2];
        for i in 0..spp {
            let (u, v) = sampler.sample_2d(p, i, spp, key, Dimension::Light(0));
            means[0] += smooth(u, v);
            means[1] += edge(u, v);
        }
        for k in 0..2 {
            let e = means[k] / f64::from(spp) - exact[k];
            sums[k] += e * e;
        }
    }
    sums.map(|s| (s / f64::from(pixels.max(1))).sqrt())
}

/// PCG32 (O'Neill 2014, XSH-RR output on a 64-bit LCG): a small, seeded, sequential generator for test data.
///
/// The same seed gives the same sequence on every machine and run. It is not used by the renderer (whose random
/// numbers are keyed by pixel, sample and bounce, see [`sample_2d`]), and it is no cryptographic generator.
#[derive(Clone, Debug)]
pub struct Pcg32 {
    state: u64,
}

impl Pcg32 {
    const MULTIPLIER: u64 = 6_364_136_223_846_793_005;
    const INCREMENT: u64 = 1_442_695_040_888_963_407;

    /// A generator seeded with `seed`; different seeds give unrelated sequences.
    pub fn new(seed: u64) -> Pcg32 {
        let mut rng = Pcg32 { state: seed.wrapping_mul(Self::MULTIPLIER).wrapping_add(Self::INCREMENT) };
        rng.next_u32();
        rng
    }

    /// The next 32 uniformly distributed bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MULTIPLIER).wrapping_add(Self::INCREMENT);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in `[0, 1)`: 24 random bits, so every value is exact in `f32` and 1 is never returned.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }

    /// Each component uniform in `[lo, hi)`: a uniform point in a cube.
    pub fn vec3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    /// A uniformly distributed unit vector (rejection sampling in the unit ball).
    pub fn direction(&mut self) -> Vec3 {
        loop {
            let v = self.vec3(-1.0, 1.0);
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }

    /// Uniform in `0..n` (with the slight bias of a modulo, irrelevant for test data).
    ///
    /// # Panics
    /// If `n` is 0.
    pub fn below(&mut self, n: u32) -> u32 {
        assert!(n > 0, "Pcg32::below(0)");
        self.next_u32() % n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_in_unit_interval_and_keyed() {
        let mut sum = 0.0f64;
        let key = PathKey::ROOT;
        for p in 0..1000 {
            let (a, b) = sample_2d(p, 3, key, Dimension::PixelJitter);
            assert!((0.0..1.0).contains(&a) && (0.0..1.0).contains(&b));
            sum += f64::from(a + b);
            assert_eq!((a, b), sample_2d(p, 3, key, Dimension::PixelJitter));
            assert_ne!((a, b), sample_2d(p, 4, key, Dimension::PixelJitter));
            assert_ne!((a, b), sample_2d(p, 3, key, Dimension::Lens));
            assert_ne!((a, b), sample_2d(p, 3, key, Dimension::Light(0)));
            assert_ne!(sample_2d(p, 3, key, Dimension::Light(0)), sample_2d(p, 3, key, Dimension::Light(1)));
            assert_ne!((a, b), sample_2d(p, 3, key.child(RayType::Reflection, 0), Dimension::PixelJitter));
        }
        assert!((sum / 2000.0 - 0.5).abs() < 0.03, "mean {}", sum / 2000.0);
    }

    /// Every power-of-two run of samples from 0 is a (0, m, 2)-net: for 2^m points, exactly one in every elementary
    /// interval of area 2^-m (boxes of 2^-a by 2^-(m-a)), for every pixel, key and dimension.
    #[test]
    fn power_of_two_runs_are_stratified_in_every_elementary_interval() {
        for (p, key, dim) in [
            (0, PathKey::ROOT, Dimension::PixelJitter),
            (77, PathKey::ROOT.child(RayType::GlossyReflection, 3), Dimension::Bounce),
            (123_456, PathKey::ROOT.child(RayType::AreaShadow, 9), Dimension::Light(2)),
        ] {
            for m in 0..=8u32 {
                let n = 1u32 << m;
                let points: Vec<(u32, u32)> = (0..n)
                    .map(|i| {
                        let (x, y) = sample_2d(p, i, key, dim);
                        ((x * (1u32 << 24) as f32) as u32, (y * (1u32 << 24) as f32) as u32)
                    })
                    .collect();
                for a in 0..=m {
                    let mut cells = vec![0u32; n as usize];
                    for &(x, y) in &points {
                        let (cx, cy) = (x >> (24 - a), y >> (24 - (m - a)));
                        cells[((cx << (m - a)) | cy) as usize] += 1;
                    }
                    assert!(cells.iter().all(|&c| c == 1), "pixel {p}, {n} points, {a}-split: {cells:?}");
                }
            }
        }
    }

    /// A point as the integer coordinates of its cell in a `columns x rows` grid.
    fn cell_of((u, v): (f32, f32), columns: u32, rows: u32) -> (u32, u32) {
        ((u * columns as f32) as u32, (v * rows as f32) as u32)
    }

    #[test]
    fn permutations_are_bijections_and_uniform() {
        for n in (1..=70).chain([255, 256, 257, 1000]) {
            for seed in [0, 1, 0xdead_beef_u64, u64::MAX, 0x1234_5678_9abc_def0] {
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let j = permute(i, n, seed);
                    assert!(j < n && !seen[j as usize], "n {n} seed {seed:#x}: {i} -> {j}");
                    seen[j as usize] = true;
                }
            }
        }
        // Over seeds, element 0 lands on each of 0..5 about equally often: 10,000 draws, 2,000 +- 5 sigma (~200).
        let mut counts = [0u32; 5];
        for s in 0..10_000u64 {
            counts[permute(0, 5, mix64(s)) as usize] += 1;
        }
        assert!(counts.iter().all(|&c| (1800..=2200).contains(&c)), "{counts:?}");
    }

    #[test]
    fn strata_grid_is_the_squarest_that_holds_the_count() {
        for (count, grid) in [(1, (1, 1)), (2, (2, 1)), (3, (2, 2)), (4, (2, 2)), (5, (3, 2)), (7, (3, 3))] {
            assert_eq!(strata_grid(count), grid, "count {count}");
        }
        assert_eq!(strata_grid(256), (16, 16));
        assert_eq!(strata_grid(2112), (46, 46));
        assert_eq!(strata_grid(1 << 24), (4096, 4096));
        for count in 1..3000 {
            let (c, r) = strata_grid(count);
            assert!(c * r >= count && c * r - count < c && r <= c, "count {count}: {c}x{r}");
        }
    }

    /// The points of one pixel: all `count` values of one key, by index.
    fn pixel_points(x: u32, y: u32, count: u32, path: PathKey, dim: Dimension) -> Vec<(f32, f32)> {
        (0..count).map(|i| stratified_2d(x, y, y * 64 + x, i, count, path, dim)).collect()
    }

    /// For a square count, each pixel has exactly one point per stratum of its `sqrt(count)` grid; and any count
    /// puts its points in distinct cells of [`strata_grid`].
    #[test]
    fn stratified_puts_one_sample_in_every_stratum() {
        let keys = [
            (PathKey::ROOT, Dimension::PixelJitter),
            (PathKey::ROOT, Dimension::Lens),
            (PathKey::ROOT.child(RayType::GlossyReflection, 3), Dimension::Bounce),
            (PathKey::ROOT.child(RayType::AreaShadow, 0), Dimension::Light(2)),
        ];
        for (path, dim) in keys {
            for (x, y) in [(0, 0), (5, 3), (63, 47)] {
                for count in [1u32, 2, 3, 4, 5, 7, 8, 9, 12, 16, 32, 49, 64, 100, 256, 1000, 1024] {
                    let (columns, rows) = strata_grid(count);
                    let mut cells = vec![0u32; (columns * rows) as usize];
                    for p in pixel_points(x, y, count, path, dim) {
                        assert!((0.0..1.0).contains(&p.0) && (0.0..1.0).contains(&p.1));
                        let (cx, cy) = cell_of(p, columns, rows);
                        cells[(cy * columns + cx) as usize] += 1;
                    }
                    let used = cells.iter().filter(|&&c| c == 1).count();
                    assert!(cells.iter().all(|&c| c <= 1) && used == count as usize, "count {count}: {cells:?}");
                    if columns * columns == count {
                        assert!(cells.iter().all(|&c| c == 1));
                    }
                }
            }
        }
    }

    /// The 16 pixels of a 4x4 tile take distinct sub-cells of every stratum: together their `16 * count` points
    /// stratify the grid 4 times finer on each side, one point per fine cell; so no two neighbours in a tile share a
    /// pattern. Every tile draws its own pattern: the same place in another tile has other points.
    #[test]
    fn interleaving_tiles_stratify_finely_and_each_tile_draws_its_own() {
        const T: u32 = INTERLEAVE_TILE;
        let (path, dim) = (PathKey::ROOT.child(RayType::AreaShadow, 1), Dimension::Light(0));
        for count in [1u32, 4, 16, 64] {
            let (c, _) = strata_grid(count);
            let fine = c * T;
            for (x0, y0) in [(0, 0), (8, 4), (20, 40)] {
                let mut cells = vec![0u32; (fine * fine) as usize];
                for (dx, dy) in (0..T * T).map(|k| (k % T, k / T)) {
                    for p in pixel_points(x0 + dx, y0 + dy, count, path, dim) {
                        let (cx, cy) = cell_of(p, fine, fine);
                        cells[(cy * fine + cx) as usize] += 1;
                    }
                }
                assert!(cells.iter().all(|&n| n == 1), "count {count}, tile at ({x0}, {y0}): {cells:?}");
            }
        }
        let sorted = |mut v: Vec<(f32, f32)>| {
            v.sort_by(|a, b| a.partial_cmp(b).unwrap());
            v
        };
        for count in [4u32, 7, 16, 30] {
            for (x, y) in [(1, 2), (6, 9)] {
                let here = pixel_points(x, y, count, path, dim);
                for (ox, oy) in [(T, 0), (0, T), (2 * T, 3 * T)] {
                    let there = pixel_points(x + ox, y + oy, count, path, dim);
                    assert_ne!(sorted(here.clone()), sorted(there), "count {count}: ({x}, {y}) + ({ox}, {oy})");
                }
                for (ox, oy) in [(1, 0), (0, 1), (1, 1), (T - 1, 0)] {
                    let there = pixel_points(x + ox, y + oy, count, path, dim);
                    assert_ne!(sorted(here.clone()), sorted(there), "count {count}: neighbour ({ox}, {oy})");
                }
            }
        }
    }

    /// Two dimensions of one sample are not correlated: over the 64 samples of a pixel, the sub-pixel cell and the
    /// lens cell of one sample pair up as a random permutation would, not as the identity.
    #[test]
    fn dimensions_of_one_sample_are_decorrelated() {
        let mut same = 0;
        for pixel in 0..64u32 {
            let (x, y) = (pixel % 8, pixel / 8);
            let a = pixel_points(x, y, 64, PathKey::ROOT, Dimension::PixelJitter);
            let b = pixel_points(x, y, 64, PathKey::ROOT, Dimension::Lens);
            same += a.iter().zip(&b).filter(|(p, q)| cell_of(**p, 8, 8) == cell_of(**q, 8, 8)).count();
        }
        // A random pairing matches cells 1 time in 64: 64 expected over 64 pixels of 64 samples.
        assert!(same < 120, "{same} of 4096 samples share their cell across two dimensions");
    }

    #[test]
    fn the_default_sampler_is_sobol_and_gives_its_values() {
        assert_eq!(SamplerKind::default(), SamplerKind::Sobol);
        assert_eq!(SAMPLER, "owen-sobol-1");
        let s = Sampler::new(SamplerKind::default(), 33);
        for (pixel, index) in [(0, 0), (40, 3), (1000, 77)] {
            let key = PathKey::ROOT.child(RayType::GlossyReflection, 1);
            assert_eq!(
                s.sample_2d(pixel, index, 128, key, Dimension::Bounce),
                sample_2d(pixel, index, key, Dimension::Bounce)
            );
        }
        for kind in SamplerKind::ALL {
            assert_eq!(kind.key().parse::<SamplerKind>(), Ok(kind));
        }
        assert_eq!(
            "halton".parse::<SamplerKind>(),
            Err("unknown sampler 'halton' (expected sobol, stratified or independent)".to_string())
        );
    }

    #[test]
    fn child_keys_are_unique_per_slot_and_do_not_repeat_with_depth() {
        let mut seen = std::collections::HashSet::new();
        let parent = PathKey::ROOT.child(RayType::Reflection, 0);
        for kind in RayType::ALL {
            for index in 0..2000 {
                assert!(seen.insert(parent.child(kind, index)), "{kind:?} {index}");
            }
        }
        // A chain of first children 1000 deep (max_depth's limit) never revisits a key: the old depth & 0xFF key
        // gave depth 256 the samples of depth 0.
        let mut chain = std::collections::HashSet::new();
        let mut k = PathKey::ROOT;
        for _ in 0..=1000 {
            assert!(chain.insert(k));
            k = k.child(RayType::GlossyReflection, 0);
        }
    }

    /// RMSE of the mean of `spp` samples over 4096 pixels ([`analytic_rmse`]): both stratified samplers beat
    /// independent samples at every count, and by far at high counts.
    #[test]
    fn stratified_samples_converge_faster_than_independent_ones() {
        for spp in [4u32, 16, 64, 256] {
            let [iid, stratified, sobol] = [SamplerKind::Independent, SamplerKind::Stratified, SamplerKind::Sobol]
                .map(|k| analytic_rmse(k, spp, 4096));
            eprintln!("spp {spp:>4}: independent {iid:?}, stratified {stratified:?}, sobol {sobol:?}");
            // At 4 spp the 2x2 grid gains nothing on the smooth integrand, which is symmetric about the cells'
            // common corner: from 16 on it must.
            for k in usize::from(spp == 4)..2 {
                assert!(stratified[k] < iid[k], "spp {spp}, integrand {k}");
            }
            assert!(sobol[0] < iid[0] && sobol[1] < iid[1], "spp {spp}");
            if spp == 256 {
                // Jittered strata gain less than Sobol' on the smooth integrand (8x here, 40x for Sobol'): the
                // Sobol' net is stratified in 256 strata along each axis too, the 16x16 grid only in 16.
                assert!(stratified[0] < iid[0] / 6.0 && stratified[1] < iid[1] / 3.0, "256 spp");
                assert!(sobol[0] < iid[0] / 10.0 && sobol[1] < iid[1] / 3.0, "256 spp");
            }
        }
        // With one sample a pixel nothing is stratified within it: all three are one uniform point, as good.
        let one = SamplerKind::ALL.map(|k| analytic_rmse(k, 1, 4096));
        for [s, e] in one {
            assert!((s - one[2][0]).abs() < 0.15 * s && (e - one[2][1]).abs() < 0.15 * e, "{one:?}");
        }
    }

    #[test]
    fn pcg32_sequence_is_frozen() {
        // Test data everywhere derives from this sequence (values from an independent Python transcription of
        // XSH-RR on this LCG): a change here silently changes every random test case.
        let mut a = Pcg32::new(42);
        let first: Vec<u32> = (0..4).map(|_| a.next_u32()).collect();
        assert_eq!(first, [242_089_394, 3_457_789_919, 3_637_502_659, 19_596_830]);
        assert_ne!(Pcg32::new(43).next_u32(), first[0]);
        for _ in 0..10_000 {
            let f = a.next_f32();
            assert!((0.0..1.0).contains(&f));
            assert!(a.below(7) < 7);
            let d = a.direction();
            assert!((d.length() - 1.0).abs() < 1e-5);
        }
    }
}
