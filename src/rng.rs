//! Random numbers keyed by what they are for, never by the order in which work happens to run.
//!
//! Every sample value is a hash of (pixel, sample, dimension, depth). The dimension names the use (sub-pixel
//! jitter, lens, light sample, time, ...) and the depth the bounce it belongs to, so the same scene gives the same
//! image whatever the policy, packet size or thread count.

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
