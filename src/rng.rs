//! Random numbers keyed by what they are for, never by the order in which work happens to run.
//!
//! Every sample value is a hash of (pixel, sample, dimension). The dimension names the use (sub-pixel x, lens u,
//! light sample, time, ...) and the bounce it belongs to, so the same scene gives the same image whatever the policy,
//! packet size or thread count.
//!
//! Split renders rely on this too ([`crate::split`]): a sample's values may depend on the pixel, the sample index,
//! the dimension, the bounce, the scene and its total spp, and on nothing else: never on the chunk, tile or
//! sample range being rendered. Rendering samples `4..8` must give exactly the samples `4..8` of a full render.
//! Whoever changes any sample value changes [`SAMPLER`] too, so parts of the two samplers refuse to merge.

/// The name of the sampler, recorded in every part file ([`crate::split::part`]): parts merge only with parts of the
/// same sampler. Change it with any change to the values this module (or the stratification built on it) gives.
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

/// One well-mixed 32-bit hash of a 64-bit key (the "lowbias32"-style finaliser of SplitMix64, truncated).
#[inline]
fn mix64(mut x: u64) -> u64 {
    x ^= x >> 30;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Two uniform values in `[0, 1)` for `dimension` at `depth`, keyed by pixel and sample.
#[inline]
pub fn sample_2d(pixel: u32, sample: u32, dimension: Dimension, depth: u32) -> (f32, f32) {
    let key = (u64::from(pixel) << 32) | u64::from(sample);
    let dim = (u64::from(dimension as u32) << 8) | u64::from(depth & 0xFF);
    let h = mix64(mix64(key) ^ dim.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    // 24 bits per value: exactly representable in f32, so the result is strictly below 1.
    let scale = 1.0 / (1u32 << 24) as f32;
    (((h >> 40) as u32) as f32 * scale, (((h >> 8) & 0xFF_FFFF) as u32) as f32 * scale)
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
}
