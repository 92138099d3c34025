//! Random numbers: keyed ones for rendering, and one sequential generator for tests, benches and examples.
//!
//! Rendering never draws from a stream. Every sample value is a pure function of (pixel, sample index, path key,
//! dimension), see [`sample_2d`]: the dimension names the use (sub-pixel position, lens, a light's point, a glossy
//! direction, ...), and the [`PathKey`] the ray it belongs to, a hash of the chain of child slots from the camera
//! ray down, which no policy can change. So the same scene gives the same image whatever the policy, packet size,
//! thread count, tile or sample range: rendering samples `4..8` gives exactly the samples `4..8` of a full render.
//!
//! The values are Owen-scrambled Sobol' points (Burley, "Practical Hash-based Owen Scrambling", JCGT 9(4) 2020):
//! for one (pixel, path key, dimension) the sample indices `0, 1, 2, ...` give the 2-D Sobol' sequence, its index
//! shuffled and its values scrambled by nested uniform (Owen) scrambling, seeded by a hash of the key. Any
//! power-of-two run of indices from 0 is then stratified in every elementary interval, and different keys give
//! statistically independent sequences ("padding"), so dimensions need no joint table. Where one ray sends `N`
//! rays of one kind (several light samples, several glossy children), ray `j` of pixel sample `s` takes index
//! `s * N + j`, and all `spp * N` are stratified together.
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

/// The name of the sampler, recorded in every part file ([`crate::split::part`]): parts merge only with parts of the
/// same sampler. Change it with any change to the values [`sample_2d`] (or a stratification built on it) gives.
pub const SAMPLER: &str = "owen-sobol-1";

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

/// Independent uniform values for the same key: a plain hash, no stratification. Only for measuring what the
/// stratified sampler gains; rendering never uses it.
#[doc(hidden)]
#[inline]
pub fn independent_2d(pixel: u32, index: u32, path: PathKey, dimension: Dimension) -> (f32, f32) {
    let h = mix64(mix64(path.0 ^ (u64::from(pixel) << 20)) ^ dimension.id().wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let h = mix64(h ^ u64::from(index).wrapping_mul(0xd6e8_feb8_6659_fd93));
    (unit((h >> 32) as u32), unit(h as u32))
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

    /// RMSE of the mean of `spp` samples over 4096 pixels, for a smooth integrand (the irradiance form factor of a
    /// square light seen from below, as a function of the light point) and a discontinuous one (a pixel cut by an
    /// edge): the stratified sampler beats independent samples at every count, and by far at high counts.
    #[test]
    fn stratified_samples_converge_faster_than_independent_ones() {
        let table = convergence_table();
        for (spp, [smooth_iid, smooth_sobol, edge_iid, edge_sobol]) in &table {
            eprintln!(
                "spp {spp:>4}: smooth {smooth_iid:.2e} -> {smooth_sobol:.2e}, edge {edge_iid:.2e} -> {edge_sobol:.2e}"
            );
            assert!(smooth_sobol < smooth_iid && edge_sobol < edge_iid, "spp {spp}");
        }
        let (_, [si, ss, ei, es]) = table[table.len() - 1];
        assert!(ss < si / 10.0 && es < ei / 3.0, "at 256 spp: smooth {si} -> {ss}, edge {ei} -> {es}");
    }

    /// `(spp, [smooth independent, smooth stratified, edge independent, edge stratified])` RMSEs.
    pub(crate) fn convergence_table() -> Vec<(u32, [f64; 4])> {
        // The point-to-square form factor integrand: a unit-radiance 2x2 light at height 1 over the receiver's
        // point, cos * cos / r^2 / pi per unit area, integrated over the light by area sampling; exact 0.554126.
        let smooth = |u: f32, v: f32| {
            let (x, z) = (2.0 * f64::from(u) - 1.0, 2.0 * f64::from(v) - 1.0);
            let r2 = x * x + z * z + 1.0;
            4.0 / (std::f64::consts::PI * r2 * r2)
        };
        // A pixel cut by the line x + 0.37 y = 0.61: the covered fraction.
        let edge = |u: f32, v: f32| f64::from(u8::from(f64::from(u) + 0.37 * f64::from(v) < 0.61));
        let exact_edge = {
            // Area of {u + 0.37 v < 0.61} in the unit square: the line crosses v = 0 at 0.61 and v = 1 at 0.24.
            (0.61 + 0.24) / 2.0
        };
        let mut out = Vec::new();
        for spp in [4u32, 16, 64, 256] {
            let mut sums = [0.0f64; 4];
            for p in 0..4096u32 {
                let key = PathKey::ROOT.child(RayType::AreaShadow, p % 7);
                let mean = |f: &dyn Fn(f32, f32) -> f64, g: fn(u32, u32, PathKey, Dimension) -> (f32, f32)| {
                    (0..spp).map(|i| g(p, i, key, Dimension::Light(0))).map(|(u, v)| f(u, v)).sum::<f64>()
                        / f64::from(spp)
                };
                let e = [
                    mean(&smooth, independent_2d) - 0.554126,
                    mean(&smooth, sample_2d) - 0.554126,
                    mean(&edge, independent_2d) - exact_edge,
                    mean(&edge, sample_2d) - exact_edge,
                ];
                for (s, e) in sums.iter_mut().zip(e) {
                    *s += e * e;
                }
            }
            out.push((spp, sums.map(|s| (s / 4096.0).sqrt())));
        }
        out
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
