//! Random numbers: keyed ones for rendering, and one sequential generator for tests, benches and examples.
//!
//! Rendering never draws from a stream: every sample value is a hash of (pixel, sample, dimension, depth), see
//! [`sample_2d`]. The dimension names the use (sub-pixel jitter, lens, light sample, time, ...) and the depth the
//! bounce it belongs to, so the same scene gives the same image whatever the policy, packet size or thread count.
//!
//! Split renders rely on this too ([`crate::split`]): a sample's values may depend on the pixel, the sample index,
//! the dimension, the bounce, the scene and its total spp, and on nothing else: never on the chunk, tile or
//! sample range being rendered. Rendering samples `4..8` must give exactly the samples `4..8` of a full render.
//! Whoever changes any sample value changes [`SAMPLER`] too, so parts of the two samplers refuse to merge.
//!
//! Test data (random triangle soups, ray sets for benchmarks and peer comparisons) is different: it is made once, in
//! order, on one thread, and only has to be the same on every run. [`Pcg32`] is that generator, so no test, bench or
//! example carries its own and none needs the `rand` crate.

use glam::Vec3;

/// The name of the sampler, recorded in every part file ([`crate::split::part`]): parts merge only with parts of the
/// same sampler. Change it with any change to the values [`sample_2d`] (or a stratification built on it) gives.
pub const SAMPLER: &str = "hash-jitter-1";

/// A named use of random numbers; combined with a bounce depth it becomes a sample dimension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Dimension {
    /// Sub-pixel jitter of camera rays (two values).
    PixelJitter = 0,
    /// Position on the lens, for depth of field (two values).
    Lens = 1,
    /// Time within the shutter interval, for motion blur.
    Time = 2,
    /// Point on an area light (two values).
    Light = 3,
    /// Direction of a glossy or diffuse bounce (two values).
    Bounce = 4,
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

/// Two uniform values in `[0, 1)` for `dimension` at `depth`, keyed by pixel and sample.
///
/// The key `pixel << 32 | sample` is mixed, XORed with `(dimension << 8 | depth mod 256)` times the 64-bit golden
/// ratio, and mixed again; the two values are bits 40..64 and 8..32 of the result.
#[inline]
pub fn sample_2d(pixel: u32, sample: u32, dimension: Dimension, depth: u32) -> (f32, f32) {
    let key = (u64::from(pixel) << 32) | u64::from(sample);
    let dim = (u64::from(dimension as u32) << 8) | u64::from(depth & 0xFF);
    let h = mix64(mix64(key) ^ dim.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    // 24 bits per value: exactly representable in f32, so the result is strictly below 1.
    let scale = 1.0 / (1u32 << 24) as f32;
    (((h >> 40) as u32) as f32 * scale, (((h >> 8) & 0xFF_FFFF) as u32) as f32 * scale)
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
        for p in 0..1000 {
            let (a, b) = sample_2d(p, 3, Dimension::PixelJitter, 0);
            assert!((0.0..1.0).contains(&a) && (0.0..1.0).contains(&b));
            sum += f64::from(a + b);
            assert_eq!((a, b), sample_2d(p, 3, Dimension::PixelJitter, 0));
            assert_ne!((a, b), sample_2d(p, 4, Dimension::PixelJitter, 0));
            assert_ne!((a, b), sample_2d(p, 3, Dimension::Lens, 0));
        }
        assert!((sum / 2000.0 - 0.5).abs() < 0.03, "mean {}", sum / 2000.0);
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
