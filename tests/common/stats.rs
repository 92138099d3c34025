//! Statistics for the distribution-ray-tracing tests (issue 9, `../shared/docs/drt-notes.md` §5), written here
//! rather than taken from a crate so that every formula is visible and checked (`tests/statistics.rs`):
//!
//! - special functions: `ln_gamma`, the regularised incomplete gamma `gamma_p`/`gamma_q` (the chi-square CDF),
//!   `erfc` and the normal CDF, the regularised incomplete beta `beta_inc` (Student's t CDF);
//! - per-pixel image tests against a reference mean and variance, Šidák-corrected so that a whole image has a stated
//!   false-alarm rate, writing error images when they fail ([`PixelMoments`], [`ImageTest`]);
//! - a chi-square goodness-of-fit harness for 2-D sampling routines after Mitsuba 3's `chi2.py` ([`Chi2Test`]).
//!
//! Included by `#[path]` from the test files that use it, each of which uses a subset.
#![allow(dead_code)] // each test binary uses its own subset of these helpers
#![allow(clippy::excessive_precision)] // Lanczos' coefficients as published, digits beyond f64 included

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// Relative precision the series and continued fractions below iterate to.
const EPS: f64 = 1e-15;
/// Smallest magnitude the modified Lentz algorithm lets a denominator reach (Numerical Recipes' FPMIN).
const TINY: f64 = 1e-300;

/// ln Γ(x) for x > 0: Lanczos' approximation (g = 7, 9 terms; relative error about 1e-15), with the reflection
/// formula below 1/2.
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_93,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_13,
        -176.615_029_162_140_59,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_571_6e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Γ(x) Γ(1 - x) = π / sin(πx).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    let t = x + G + 0.5;
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma P(a, x) = γ(a, x) / Γ(a), for a > 0, x ≥ 0.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x < a + 1.0 {
        gamma_series(a, x)
    } else {
        1.0 - gamma_continued_fraction(a, x)
    }
}

/// Regularised upper incomplete gamma Q(a, x) = 1 - P(a, x), computed directly where it is small, so tail
/// probabilities keep their relative precision.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        1.0
    } else if x < a + 1.0 {
        1.0 - gamma_series(a, x)
    } else {
        gamma_continued_fraction(a, x)
    }
}

/// e^-x x^a / Γ(a), the prefactor both expansions share, in logarithms so it neither overflows nor underflows early.
fn gamma_prefactor(a: f64, x: f64) -> f64 {
    (-x + a * x.ln() - ln_gamma(a)).exp()
}

/// P(a, x) by its power series, which converges quickly for x < a + 1.
fn gamma_series(a: f64, x: f64) -> f64 {
    let (mut ap, mut term) = (a, 1.0 / a);
    let mut sum = term;
    for _ in 0..100_000 {
        ap += 1.0;
        term *= x / ap;
        sum += term;
        if term.abs() < sum.abs() * EPS {
            break;
        }
    }
    sum * gamma_prefactor(a, x)
}

/// Q(a, x) by Legendre's continued fraction (modified Lentz), which converges quickly for x > a + 1.
fn gamma_continued_fraction(a: f64, x: f64) -> f64 {
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..100_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < TINY {
            d = TINY;
        }
        c = b + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < EPS {
            break;
        }
    }
    gamma_prefactor(a, x) * h
}

/// The complementary error function, erfc(x) = Q(1/2, x²) for x ≥ 0 and 2 - erfc(-x) below.
pub fn erfc(x: f64) -> f64 {
    if x >= 0.0 {
        gamma_q(0.5, x * x)
    } else {
        1.0 + gamma_p(0.5, x * x)
    }
}

/// The standard normal CDF Φ(z).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

/// Two-sided p-value of a standard normal statistic: 2 (1 - Φ(|z|)) = erfc(|z| / √2), without the cancellation of
/// the first form.
pub fn normal_two_sided_p(z: f64) -> f64 {
    erfc(z.abs() / std::f64::consts::SQRT_2)
}

/// The chi-square CDF with `k` degrees of freedom: P(k/2, x/2).
pub fn chi2_cdf(x: f64, k: f64) -> f64 {
    gamma_p(0.5 * k, 0.5 * x)
}

/// The chi-square upper tail (the p-value of a statistic `x`): Q(k/2, x/2).
pub fn chi2_sf(x: f64, k: f64) -> f64 {
    gamma_q(0.5 * k, 0.5 * x)
}

/// The regularised incomplete beta function I_x(a, b), for a, b > 0 and x in [0, 1] (continued fraction,
/// modified Lentz, on whichever side of the mean converges fast).
pub fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_continued_fraction(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_continued_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_continued_fraction(a: f64, b: f64, x: f64) -> f64 {
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let clamp = |v: f64| if v.abs() < TINY { TINY } else { v };
    let mut c = 1.0;
    let mut d = 1.0 / clamp(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..100_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / clamp(1.0 + aa * d);
        c = clamp(1.0 + aa / c);
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / clamp(1.0 + aa * d);
        c = clamp(1.0 + aa / c);
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

/// Degrees of freedom past which Student's t is taken as the normal distribution: the tails differ by a relative
/// t^4 / (4 df) (1.6e-5 at |t| = 5), and past here ln Γ(df/2) is so large that the incomplete beta's prefactor
/// loses more than that to rounding (8e-7 relative at 1e9 dof).
const T_AS_NORMAL: f64 = 1e7;

/// Two-sided p-value of Student's t statistic with `df` degrees of freedom: I_{df/(df+t²)}(df/2, 1/2).
pub fn student_t_two_sided_p(t: f64, df: f64) -> f64 {
    if df > T_AS_NORMAL {
        return normal_two_sided_p(t);
    }
    beta_inc(0.5 * df, 0.5, df / (df + t * t))
}

/// Student's t CDF with `df` degrees of freedom.
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * student_t_two_sided_p(t, df);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The per-test significance level that gives a family of `n` independent tests the false-alarm rate `alpha`
/// (Šidák): 1 - (1 - alpha)^(1/n), computed without cancellation.
pub fn sidak(alpha: f64, n: usize) -> f64 {
    -((1.0 - alpha).ln() / n.max(1) as f64).exp_m1()
}

// ---------------------------------------------------------------------------------------------------------------
// Per-pixel image tests.

/// Per pixel and channel, the mean and the unbiased sample variance of `batches` independent observations of it
/// (one observation = one image rendered at `spp_per_batch` samples with its own seed). `var` is the variance of
/// one observation, so the mean's variance is `var / batches`.
#[derive(Clone, Debug, PartialEq)]
pub struct PixelMoments {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Observations each pixel's mean and variance come from.
    pub batches: u32,
    /// Samples per pixel of one observation.
    pub spp_per_batch: u32,
    /// Mean, three values (RGB) per pixel, row-major.
    pub mean: Vec<f64>,
    /// Unbiased sample variance of one observation, three per pixel.
    pub var: Vec<f64>,
    /// Per channel, the mean over observations of the whole image's mean value.
    pub global_mean: [f64; 3],
    /// Per channel, the unbiased variance of one observation's image mean, from the observations themselves (so
    /// it holds however a sampler correlates pixels within an image).
    pub global_var: [f64; 3],
}

impl PixelMoments {
    /// Accumulates observations with Welford's update (stable for thousands of them).
    pub fn accumulator(width: u32, height: u32, spp_per_batch: u32) -> MomentAccumulator {
        let n = 3 * width as usize * height as usize;
        MomentAccumulator {
            width,
            height,
            spp_per_batch,
            count: 0,
            mean: vec![0.0; n],
            m2: vec![0.0; n],
            global_mean: [0.0; 3],
            global_m2: [0.0; 3],
        }
    }

    /// The moments of `images` (each `3 * width * height` linear RGB values).
    pub fn from_images<'a>(
        width: u32,
        height: u32,
        spp_per_batch: u32,
        images: impl IntoIterator<Item = &'a [f32]>,
    ) -> PixelMoments {
        let mut acc = PixelMoments::accumulator(width, height, spp_per_batch);
        for im in images {
            acc.add(im);
        }
        acc.finish()
    }

    /// Writes `STEM_mean.exr` and `STEM_var.exr` (f32 RGB) and `STEM.json` (size, batches, spp per batch, and
    /// `extra`, a JSON object describing how it was made) into `dir`.
    pub fn save(&self, dir: &Path, stem: &str, extra: serde_json::Value) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        write_exr(&dir.join(format!("{stem}_mean.exr")), self.width, self.height, &to_f32(&self.mean))?;
        write_exr(&dir.join(format!("{stem}_var.exr")), self.width, self.height, &to_f32(&self.var))?;
        let meta = serde_json::json!({
            "width": self.width, "height": self.height, "batches": self.batches,
            "spp_per_batch": self.spp_per_batch, "global_mean": self.global_mean, "global_var": self.global_var,
            "made": extra,
        });
        std::fs::write(dir.join(format!("{stem}.json")), serde_json::to_string_pretty(&meta).unwrap() + "\n")
    }

    /// Reads what [`PixelMoments::save`] wrote. Errors name the file.
    pub fn load(dir: &Path, stem: &str) -> Result<PixelMoments, String> {
        let meta_path = dir.join(format!("{stem}.json"));
        let text = std::fs::read_to_string(&meta_path).map_err(|e| format!("{}: {e}", meta_path.display()))?;
        let meta: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", meta_path.display()))?;
        let field = |k: &str| {
            meta[k].as_u64().map(|v| v as u32).ok_or_else(|| format!("{}: no integer `{k}`", meta_path.display()))
        };
        let (width, height) = (field("width")?, field("height")?);
        let triple = |k: &str| -> Result<[f64; 3], String> {
            let v: Option<Vec<f64>> = meta[k].as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect());
            v.and_then(|v| v.try_into().ok()).ok_or_else(|| format!("{}: no triple `{k}`", meta_path.display()))
        };
        let mean = read_exr(&dir.join(format!("{stem}_mean.exr")), width, height)?;
        let var = read_exr(&dir.join(format!("{stem}_var.exr")), width, height)?;
        Ok(PixelMoments {
            width,
            height,
            batches: field("batches")?,
            spp_per_batch: field("spp_per_batch")?,
            mean: mean.iter().map(|&v| f64::from(v)).collect(),
            var: var.iter().map(|&v| f64::from(v)).collect(),
            global_mean: triple("global_mean")?,
            global_var: triple("global_var")?,
        })
    }
}

/// Running per-pixel mean and sum of squared deviations (Welford).
pub struct MomentAccumulator {
    width: u32,
    height: u32,
    spp_per_batch: u32,
    count: u32,
    mean: Vec<f64>,
    m2: Vec<f64>,
    global_mean: [f64; 3],
    global_m2: [f64; 3],
}

impl MomentAccumulator {
    /// Adds one observation (an image of `3 * width * height` values).
    pub fn add(&mut self, image: &[f32]) {
        assert_eq!(image.len(), self.mean.len(), "image size differs from the accumulator's");
        self.count += 1;
        let n = f64::from(self.count);
        for ((m, m2), &x) in self.mean.iter_mut().zip(&mut self.m2).zip(image) {
            let x = f64::from(x);
            let delta = x - *m;
            *m += delta / n;
            *m2 += delta * (x - *m);
        }
        let pixels = (image.len() / 3) as f64;
        for c in 0..3 {
            let x = image.iter().skip(c).step_by(3).map(|&v| f64::from(v)).sum::<f64>() / pixels;
            let delta = x - self.global_mean[c];
            self.global_mean[c] += delta / n;
            self.global_m2[c] += delta * (x - self.global_mean[c]);
        }
    }

    /// The moments so far (the variance is 0 with fewer than two observations).
    pub fn finish(self) -> PixelMoments {
        let denom = f64::from(self.count.saturating_sub(1).max(1));
        PixelMoments {
            width: self.width,
            height: self.height,
            batches: self.count,
            spp_per_batch: self.spp_per_batch,
            var: self.m2.iter().map(|m2| m2 / denom).collect(),
            mean: self.mean,
            global_mean: self.global_mean,
            global_var: self.global_m2.map(|m2| m2 / denom),
        }
    }
}

/// How a test image is compared with the reference, per pixel and channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Comparison {
    /// Mitsuba 3's test with the reference's noise included: under the hypothesis that both come from the same
    /// renderer, the test's observations have the reference's variance `v`, so `t = (m_test - m_ref) /
    /// sqrt(v (1/n_test + 1/n_ref))` is Student's t with `n_ref - 1` degrees of freedom (normal observations).
    /// Uses only the reference's variance, which is estimated from many batches, so it keeps its power with few
    /// test batches.
    ReferenceVariance,
    /// Welch's unequal-variance t-test with Satterthwaite's degrees of freedom (Mitsuba 0.x `ttest.cpp`): uses
    /// both variances, so it needs several test batches.
    Welch,
}

/// The outcome of comparing a test image with a reference, per pixel and channel.
#[derive(Clone, Debug)]
pub struct ImageTest {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The false-alarm rate of the whole image: the probability that a correct renderer fails it.
    pub family_alpha: f64,
    /// The Šidák-corrected level of each of the `3 * width * height` pixel-channel tests.
    pub alpha: f64,
    /// p-value per pixel and channel.
    pub p: Vec<f64>,
    /// p-value per channel of the whole image's mean: a bias too small to show in any one pixel but present in
    /// many (energy lost everywhere) shows here. Part of the family the Šidák level is computed for.
    pub global_p: [f64; 3],
    /// The test image's mean, per pixel and channel.
    pub image: Vec<f64>,
    /// The reference mean.
    pub reference: Vec<f64>,
    /// The reference's variance of one observation.
    pub reference_var: Vec<f64>,
    /// Pixels that may fail with the image still passing ([`ImageTest::tolerating`]).
    pub tolerated: usize,
}

/// Welch's two-sided p-value for a difference `d` of two means whose squared standard errors are `s1` and `s2`,
/// from `n = (n1, n2)` observations, with Satterthwaite's degrees of freedom; `floor` is added to the variance.
fn welch_p(d: f64, s1: f64, s2: f64, (n1, n2): (f64, f64), floor: f64) -> f64 {
    let se = (s1 + s2 + floor).sqrt();
    let df = if s1 + s2 > 0.0 {
        (s1 + s2).powi(2) / (s1 * s1 / (n1 - 1.0).max(1.0) + s2 * s2 / (n2 - 1.0))
    } else {
        f64::INFINITY
    };
    student_t_two_sided_p(d / se, df)
}

/// The fraction of pixels Mitsuba 3's render tests let fail (`test_renders.py`: pass when 99.75% pass).
pub const MITSUBA_FAILED_FRACTION: f64 = 0.0025;

impl ImageTest {
    /// Compares `test` with `reference` (same size and samples per batch) pixel by pixel, each channel a test at
    /// the Šidák level that makes the image's false-alarm rate `family_alpha`.
    pub fn compare(test: &PixelMoments, reference: &PixelMoments, how: Comparison, family_alpha: f64) -> ImageTest {
        assert_eq!((test.width, test.height), (reference.width, reference.height), "image sizes differ");
        assert_eq!(test.spp_per_batch, reference.spp_per_batch, "observations of different sample counts");
        assert!(reference.batches >= 2, "the reference needs at least two batches for a variance");
        let (n1, n2) = (f64::from(test.batches), f64::from(reference.batches));
        let p = (0..test.mean.len())
            .map(|i| {
                let (m1, m2, v2) = (test.mean[i], reference.mean[i], reference.var[i]);
                // Pixels that every sample sees alike (background, a lamp) have zero variance; they may still differ
                // by the film's rounding (2^-28 fixed point, then f32), which this floor absorbs.
                let floor = (1e-6 * m1.abs().max(m2.abs()).max(1e-3)).powi(2);
                match how {
                    Comparison::ReferenceVariance => {
                        let se = (v2 * (1.0 / n1 + 1.0 / n2) + floor).sqrt();
                        student_t_two_sided_p((m1 - m2) / se, n2 - 1.0)
                    }
                    Comparison::Welch => welch_p(m1 - m2, test.var[i] / n1, v2 / n2, (n1, n2), floor),
                }
            })
            .collect();
        let global_p = std::array::from_fn(|c| {
            let (m1, m2) = (test.global_mean[c], reference.global_mean[c]);
            let floor = (1e-6 * m1.abs().max(m2.abs()).max(1e-3)).powi(2);
            let v = reference.global_var[c];
            match how {
                Comparison::ReferenceVariance => {
                    let se = (v * (1.0 / n1 + 1.0 / n2) + floor).sqrt();
                    student_t_two_sided_p((m1 - m2) / se, n2 - 1.0)
                }
                Comparison::Welch => welch_p(m1 - m2, test.global_var[c] / n1, v / n2, (n1, n2), floor),
            }
        });
        ImageTest {
            width: test.width,
            height: test.height,
            family_alpha,
            alpha: sidak(family_alpha, test.mean.len() + 3),
            p,
            global_p,
            image: test.mean.clone(),
            reference: reference.mean.clone(),
            reference_var: reference.var.clone(),
            tolerated: 0,
        }
    }

    /// Pixels (not channels) with some channel below the corrected level.
    pub fn failed_pixels(&self) -> Vec<usize> {
        (0..self.p.len() / 3).filter(|&px| self.p[3 * px..3 * px + 3].iter().any(|&p| p < self.alpha)).collect()
    }

    /// True when at most [`ImageTest::tolerated`] pixels fail (none, unless [`ImageTest::tolerating`] said
    /// otherwise) and no whole-image test rejects.
    pub fn passed(&self) -> bool {
        self.failed_pixels().len() <= self.tolerated && self.global_p.iter().all(|&p| p >= self.alpha)
    }

    /// Lets a fraction of the pixels fail, as Mitsuba 3's render tests do (they pass an image when 99.75% of its
    /// pixels pass, [`MITSUBA_FAILED_FRACTION`]): a pixel whose estimator has a heavy tail (a caustic path found by
    /// one sample in thousands) breaks the normality the per-pixel test assumes, and only there does a correct
    /// renderer fail more often than the Šidák level says. Systematic errors fail many pixels or the image's mean.
    pub fn tolerating(mut self, fraction: f64) -> ImageTest {
        self.tolerated = (fraction * (self.p.len() / 3) as f64).floor() as usize;
        self
    }

    /// The smallest p-value and the pixel `(x, y)` it belongs to.
    pub fn worst(&self) -> (f64, (u32, u32)) {
        let (i, p) = self.p.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, 1.0));
        let px = (i / 3) as u32;
        (p, (px % self.width, px / self.width))
    }

    /// Writes the error images into `dir`: `image` and `reference` (EXR and PNG), `reference_var` (EXR),
    /// `failed` (1 where a pixel fails, PNG and EXR) and `pvalue` (the pixel's smallest p-value, EXR; and
    /// `-log10 p` scaled so that the rejection level is 1, PNG). Returns `dir`.
    pub fn write_error_images(&self, dir: &Path) -> std::io::Result<PathBuf> {
        std::fs::create_dir_all(dir)?;
        let (w, h) = (self.width, self.height);
        for (name, values) in [("image", &self.image), ("reference", &self.reference)] {
            write_exr(&dir.join(format!("{name}.exr")), w, h, &to_f32(values))?;
            write_exr(&dir.join(format!("{name}.png")), w, h, &to_f32(values))?;
        }
        write_exr(&dir.join("reference_var.exr"), w, h, &to_f32(&self.reference_var))?;
        let failed = self.failed_pixels();
        let mut mask = vec![0.0f32; self.p.len()];
        for px in failed {
            mask[3 * px..3 * px + 3].fill(1.0);
        }
        write_exr(&dir.join("failed.exr"), w, h, &mask)?;
        write_exr(&dir.join("failed.png"), w, h, &mask)?;
        let min_p: Vec<f32> =
            self.p.chunks(3).flat_map(|c| [c.iter().copied().fold(1.0, f64::min) as f32; 3]).collect();
        write_exr(&dir.join("pvalue.exr"), w, h, &min_p)?;
        let level = -self.alpha.log10();
        let scaled: Vec<f32> = min_p.iter().map(|&p| (-f64::from(p).max(1e-300).log10() / level) as f32).collect();
        write_exr(&dir.join("pvalue.png"), w, h, &scaled)?;
        Ok(dir.to_path_buf())
    }

    /// Panics with a one-paragraph summary if the image fails, after writing the error images into a folder under
    /// the test target's temporary directory, which the message names.
    pub fn assert_passed(&self, name: &str) {
        if self.passed() {
            return;
        }
        let dir = failure_dir(name);
        let written = self.write_error_images(&dir);
        let (p, (x, y)) = self.worst();
        let i = 3 * (y * self.width + x) as usize;
        let at = |v: &[f64]| format!("[{:.4e}, {:.4e}, {:.4e}]", v[i], v[i + 1], v[i + 2]);
        panic!(
            "{name}: {} of {} pixels differ from the reference ({} tolerated), whole-image p-values {:.2e} (per-test level {:.3e}, \
             Šidák for an image false-alarm rate of {}); smallest pixel p-value {p:.3e} at pixel ({x}, {y}): {} \
             against the reference's {} (batch variance {}); error images: {}",
            self.failed_pixels().len(),
            self.p.len() / 3,
            self.tolerated,
            self.global_p.iter().copied().fold(1.0, f64::min),
            self.alpha,
            self.family_alpha,
            at(&self.image),
            at(&self.reference),
            at(&self.reference_var),
            match written {
                Ok(d) => d.display().to_string(),
                Err(e) => format!("could not be written to {} ({e})", dir.display()),
            }
        );
    }
}

/// A folder for a failing test's diagnostic files, under cargo's per-target temporary directory.
pub fn failure_dir(name: &str) -> PathBuf {
    let safe: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    Path::new(option_env!("CARGO_TARGET_TMPDIR").unwrap_or("target/tmp")).join("drt-failures").join(safe)
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Writes linear RGB through raystream's own writer (EXR or PNG by extension).
pub fn write_exr(path: &Path, width: u32, height: u32, rgb: &[f32]) -> std::io::Result<()> {
    raystream::output::write_image(path, width, height, rgb).map_err(|e| std::io::Error::other(e.to_string()))
}

/// Reads an RGB EXR of the given size into linear f32 RGB values (row-major, top row first).
pub fn read_exr(path: &Path, width: u32, height: u32) -> Result<Vec<f32>, String> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| (resolution.width(), vec![0.0f32; 3 * resolution.width() * resolution.height()]),
        |(w, px): &mut (usize, Vec<f32>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = 3 * (pos.y() * *w + pos.x());
            px[i..i + 3].copy_from_slice(&[r, g, b]);
        },
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    let size = image.layer_data.size;
    if (size.width(), size.height()) != (width as usize, height as usize) {
        return Err(format!("{}: {}x{}, expected {width}x{height}", path.display(), size.width(), size.height()));
    }
    Ok(image.layer_data.channel_data.pixels.1)
}

// ---------------------------------------------------------------------------------------------------------------
// Chi-square goodness of fit for sampling routines.

/// Where a sampling routine's samples live, and the 2-D parameterisation the histogram is taken in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// Unit directions, binned in (φ ∈ [-π, π], z = cos θ ∈ [-1, 1]) (Mitsuba's spherical domain). The map has unit
    /// Jacobian (dω = dφ dz), so a pdf per steradian integrates over a cell as is.
    Sphere,
    /// Points of the rectangle `[x0, x1] x [y0, y1]` (z ignored), with a pdf per unit area.
    Plane {
        /// Left edge.
        x0: f64,
        /// Right edge.
        x1: f64,
        /// Bottom edge.
        y0: f64,
        /// Top edge.
        y1: f64,
    },
}

impl Domain {
    fn bounds(self) -> [f64; 4] {
        match self {
            Domain::Sphere => [-PI, PI, -1.0, 1.0],
            Domain::Plane { x0, x1, y0, y1 } => [x0, x1, y0, y1],
        }
    }

    /// The histogram coordinates of a sample, or `None` if it is not in the domain (a direction not of unit
    /// length, a point outside the rectangle, anything not finite).
    fn coords_of(self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p.iter().any(|c| !c.is_finite()) {
            return None;
        }
        match self {
            Domain::Sphere => {
                let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                ((len - 1.0).abs() < 1e-4).then(|| [p[1].atan2(p[0]), (p[2] / len).clamp(-1.0, 1.0)])
            }
            Domain::Plane { x0, x1, y0, y1 } => {
                ((x0..=x1).contains(&p[0]) && (y0..=y1).contains(&p[1])).then_some([p[0], p[1]])
            }
        }
    }

    /// The domain point at histogram coordinates `c`.
    fn point_at(self, c: [f64; 2]) -> [f64; 3] {
        match self {
            Domain::Sphere => {
                let s = (1.0 - c[1] * c[1]).max(0.0).sqrt();
                [s * c[0].cos(), s * c[0].sin(), c[1]]
            }
            Domain::Plane { .. } => [c[0], c[1], 0.0],
        }
    }
}

/// A chi-square test of a 2-D sampling routine against its density (Mitsuba 3 `chi2.py`, ../shared/docs/drt-notes.md
/// §5): histogram `samples` draws, integrate the pdf over every cell, pool cells whose expected count is below 5,
/// and reject the routine when the upper-tail p-value is below the Šidák level for `test_count` tests at `alpha`.
#[derive(Clone, Debug)]
pub struct Chi2Test {
    /// The domain and its parameterisation.
    pub domain: Domain,
    /// Cells along the second coordinate (cos θ or y); the first gets twice as many on the sphere and as many on a
    /// plane. Even, so that z = 0 (a hemisphere's edge) is a cell boundary.
    pub res: usize,
    /// Samples drawn.
    pub samples: usize,
    /// Simpson points per cell side for integrating the pdf (odd; 5 by default; more for sharply peaked pdfs).
    pub ires: usize,
    /// False-alarm rate over the whole family of tests.
    pub alpha: f64,
    /// Number of tests in the family (the Šidák correction's n).
    pub test_count: usize,
    /// Seed of the sample generator.
    pub seed: u64,
}

impl Chi2Test {
    /// Mitsuba's defaults: 50 x 100 cells on the sphere, a million samples, alpha 0.01 for one test.
    pub fn new(domain: Domain) -> Chi2Test {
        Chi2Test { domain, res: 50, samples: 1_000_000, ires: 5, alpha: 0.01, test_count: 1, seed: 7 }
    }

    fn cells(&self) -> (usize, usize) {
        match self.domain {
            Domain::Sphere => (2 * self.res, self.res),
            Domain::Plane { .. } => (self.res, self.res),
        }
    }

    /// Runs the test. `sample` maps a uniform point of [0,1)² to a domain point (a unit direction, or a point whose
    /// z is ignored), or `None` for a failed sample (it counts as weight 0, as in Mitsuba). `pdf` is the density of
    /// a domain point (per steradian or per unit area).
    pub fn run(
        &self,
        mut sample: impl FnMut([f64; 2]) -> Option<[f64; 3]>,
        pdf: impl Fn([f64; 3]) -> f64,
    ) -> Chi2Outcome {
        let (nx, ny) = self.cells();
        let [x0, x1, y0, y1] = self.domain.bounds();
        let (dx, dy) = ((x1 - x0) / nx as f64, (y1 - y0) / ny as f64);
        let mut observed = vec![0.0f64; nx * ny];
        let mut outside = 0usize;
        let mut rng = raystream::rng::Pcg32::new(self.seed);
        let uniform = |rng: &mut raystream::rng::Pcg32| {
            // 48 random bits: finer than f32's 24, so no stratum of a million samples repeats a value.
            let hi = u64::from(rng.next_u32()) << 16 | u64::from(rng.next_u32() >> 16);
            hi as f64 / (1u64 << 48) as f64
        };
        for _ in 0..self.samples {
            let u = [uniform(&mut rng), uniform(&mut rng)];
            let Some(p) = sample(u) else { continue };
            match self.domain.coords_of(p) {
                Some([cx, cy]) => {
                    let ix = (((cx - x0) / dx) as usize).min(nx - 1);
                    let iy = (((cy - y0) / dy) as usize).min(ny - 1);
                    observed[iy * nx + ix] += 1.0;
                }
                None => outside += 1,
            }
        }
        // Composite Simpson over each cell, `ires` points per side (an odd count: an even number of intervals).
        let k = self.ires.max(3) | 1;
        let simpson = |i: usize| -> f64 {
            if i == 0 || i == k - 1 {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            }
        };
        let norm = dx * dy / (9.0 * ((k - 1) * (k - 1)) as f64);
        let mut expected = vec![0.0f64; nx * ny];
        let mut negative_pdf = false;
        for iy in 0..ny {
            for ix in 0..nx {
                let mut sum = 0.0;
                for a in 0..k {
                    for b in 0..k {
                        let cx = x0 + dx * (ix as f64 + a as f64 / (k - 1) as f64);
                        let cy = y0 + dy * (iy as f64 + b as f64 / (k - 1) as f64);
                        let v = pdf(self.domain.point_at([cx, cy]));
                        negative_pdf |= v < 0.0 || !v.is_finite();
                        sum += simpson(a) * simpson(b) * v;
                    }
                }
                expected[iy * nx + ix] = sum * norm * self.samples as f64;
            }
        }
        let n = self.samples as f64;
        let hist_sum = observed.iter().sum::<f64>() / n;
        let pdf_sum = expected.iter().sum::<f64>() / n;
        let mut out = Chi2Outcome {
            nx,
            ny,
            statistic: 0.0,
            dof: 0,
            p_value: 0.0,
            alpha: sidak(self.alpha, self.test_count),
            problem: None,
            observed,
            expected,
        };
        if outside > 0 {
            out.problem = Some(format!("{outside} samples outside the domain (or not finite)"));
        } else if negative_pdf {
            out.problem = Some("the pdf is negative or not finite somewhere".into());
        } else if hist_sum > 1.1 || pdf_sum > 1.1 {
            out.problem = Some(format!("histogram sum {hist_sum:.4} or pdf integral {pdf_sum:.4} exceeds 1.1"));
        } else if let Some(i) = (0..nx * ny).find(|&i| out.expected[i] == 0.0 && out.observed[i] > 0.0) {
            out.problem = Some(format!(
                "cell ({}, {}) has {} samples where the pdf integrates to 0",
                i % nx,
                i / nx,
                out.observed[i]
            ));
        }
        if out.problem.is_some() {
            return out;
        }
        // Pool the cells of small expected count, in increasing order, until a pool reaches the threshold.
        const POOL: f64 = 5.0;
        let mut order: Vec<usize> = (0..nx * ny).collect();
        order.sort_by(|&a, &b| out.expected[a].total_cmp(&out.expected[b]));
        let (mut pool_obs, mut pool_exp) = (0.0, 0.0);
        let (mut stat, mut terms) = (0.0, 0usize);
        for &i in &order {
            let (o, e) = (out.observed[i], out.expected[i]);
            if e == 0.0 {
                continue;
            }
            if e < POOL || (pool_exp > 0.0 && pool_exp < POOL) {
                // A pool still below the threshold takes the next cell too, whatever its size.
                pool_obs += o;
                pool_exp += e;
                if pool_exp >= POOL {
                    stat += (pool_obs - pool_exp).powi(2) / pool_exp;
                    terms += 1;
                    (pool_obs, pool_exp) = (0.0, 0.0);
                }
            } else {
                stat += (o - e).powi(2) / e;
                terms += 1;
            }
        }
        if pool_exp > 0.0 {
            // Left over only when every cell was small: the pool is then the last term.
            stat += (pool_obs - pool_exp).powi(2) / pool_exp;
            terms += 1;
        }
        out.statistic = stat;
        if terms < 2 {
            out.problem = Some(format!("{terms} term(s) after pooling: fewer than 1 degree of freedom"));
            return out;
        }
        out.dof = terms - 1;
        out.p_value = chi2_sf(stat, out.dof as f64);
        out
    }
}

/// The result of a [`Chi2Test`].
#[derive(Clone, Debug)]
pub struct Chi2Outcome {
    /// Cells along φ (or x).
    pub nx: usize,
    /// Cells along cos θ (or y).
    pub ny: usize,
    /// The chi-square statistic after pooling.
    pub statistic: f64,
    /// Degrees of freedom: terms after pooling, minus one.
    pub dof: usize,
    /// Upper-tail probability of `statistic`.
    pub p_value: f64,
    /// The Šidák-corrected level the p-value is held to.
    pub alpha: f64,
    /// Why the test failed before any statistic was computed (samples outside the domain, a bad pdf, a histogram
    /// or pdf integral above 1.1, samples where the pdf is 0, fewer than one degree of freedom).
    pub problem: Option<String>,
    /// Sample counts per cell, row-major (rows along the second coordinate).
    pub observed: Vec<f64>,
    /// Expected counts per cell.
    pub expected: Vec<f64>,
}

impl Chi2Outcome {
    /// True when the routine passes: no problem, and the p-value at least the corrected level.
    pub fn passed(&self) -> bool {
        self.problem.is_none() && self.p_value >= self.alpha
    }

    /// Panics unless the routine passes, after writing the observed and expected histograms (EXR and PNG, scaled
    /// by the largest expected count; the top row is the largest z or y) into a folder the message names.
    pub fn assert_passed(&self, name: &str) {
        if self.passed() {
            return;
        }
        let dir = failure_dir(name);
        let _ = std::fs::create_dir_all(&dir);
        let scale = self.expected.iter().copied().fold(1.0, f64::max);
        for (file, values) in [("observed", &self.observed), ("expected", &self.expected)] {
            let mut rgb = Vec::with_capacity(3 * values.len());
            for row in (0..self.ny).rev() {
                for v in &values[row * self.nx..(row + 1) * self.nx] {
                    rgb.extend([(*v / scale) as f32; 3]);
                }
            }
            let _ = write_exr(&dir.join(format!("{file}.exr")), self.nx as u32, self.ny as u32, &rgb);
            let _ = write_exr(&dir.join(format!("{file}.png")), self.nx as u32, self.ny as u32, &rgb);
        }
        panic!(
            "{name}: chi-square test failed: {}; histograms in {}",
            match &self.problem {
                Some(p) => p.clone(),
                None => format!(
                    "statistic {:.1} with {} degrees of freedom, p = {:.3e} < {:.3e}",
                    self.statistic, self.dof, self.p_value, self.alpha
                ),
            },
            dir.display()
        );
    }
}

/// Image width of the distribution scenes' references (`tests/data/refs`) and of the renders compared with them;
/// the height keeps the scene's aspect.
pub const REF_WIDTH: u32 = 48;
/// The pool hall's width: its depth of field blurs by a fraction of a pixel at 48 pixels wide, too little for the
/// per-pixel test to see a lens sampler gone wrong.
pub const POOLHALL_WIDTH: u32 = 96;

/// scenes/NAME's scene at its reference's size.
pub fn at_reference_size(name: &str, mut scene: raystream::scene::Scene) -> raystream::scene::Scene {
    let width = if name == "poolhall" { POOLHALL_WIDTH } else { REF_WIDTH };
    let aspect = scene.image.height as f64 / scene.image.width as f64;
    scene.image.width = width;
    scene.image.height = ((width as f64 * aspect).round() as u32).max(1);
    scene
}
