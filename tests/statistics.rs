//! The statistical machinery the distribution-ray-tracing tests rely on (`tests/common/stats.rs`), checked before
//! anything is judged by it: the special functions against reference values (cdflib's rows in
//! ../shared/docs/drt-notes.md §5, closed forms, and mpmath at 30 digits); the per-pixel image test's false-alarm
//! rate and power on synthetic images whose truth is known; the chi-square harness accepting correct samplers and
//! rejecting wrong ones for each of its failure conditions.

// Reference values are quoted with all the digits mpmath gave, beyond f64's.
#![allow(clippy::excessive_precision)]

#[path = "common/stats.rs"]
mod stats;

use std::f64::consts::PI;

use raystream::rng::Pcg32;
use stats::*;

fn close(got: f64, want: f64, rel: f64, what: &str) {
    let err = (got - want).abs() / want.abs().max(1e-300);
    assert!(err <= rel, "{what}: {got:e}, want {want:e} (relative error {err:.2e} > {rel:.0e})");
}

#[test]
fn special_functions_match_reference_values() {
    // cdflib's test rows, as quoted in drt-notes §5 (6 digits).
    close(chi2_cdf(3.84, 1.0), 0.949956, 1e-6, "chi2 CDF(3.84; 1)");
    close(chi2_cdf(11.07, 5.0), 0.949990, 1e-6, "chi2 CDF(11.07; 5)");
    close(student_t_cdf(2.0, 5.0), 0.949030, 1e-6, "t CDF(2.0; 5)");
    // mpmath (mp.dps = 30): gammainc(k/2, 0, x/2, regularized=True), betainc, erfc, ncdf, log(gamma).
    close(chi2_cdf(3.84, 1.0), 0.949_956_478_751_294_9, 1e-13, "chi2 CDF(3.84; 1), full");
    close(chi2_cdf(11.07, 5.0), 0.949_990_381_377_594_5, 1e-13, "chi2 CDF(11.07; 5), full");
    close(chi2_cdf(100.0, 100.0), 0.518_808_315_472_043_3, 1e-12, "chi2 CDF(100; 100)");
    close(chi2_sf(150.0, 100.0), 9.039_320_423_540_091e-4, 1e-11, "chi2 SF(150; 100)");
    close(chi2_cdf(0.01, 3.0), 2.651_650_586_556_098_4e-4, 1e-12, "chi2 CDF(0.01; 3)");
    close(chi2_sf(5000.0, 4000.0), 1.663_315_603_880_435_2e-25, 1e-10, "chi2 SF(5000; 4000)");
    close(chi2_cdf(1e-6, 0.5), 0.029_337_383_225_123_083, 1e-12, "chi2 CDF(1e-6; 0.5)");
    close(student_t_cdf(2.0, 5.0), 0.949_030_260_585_070_8, 1e-13, "t CDF(2; 5), full");
    close(student_t_cdf(-3.5, 7.3), 4.671_569_264_242_778_8e-3, 1e-11, "t CDF(-3.5; 7.3)");
    close(1.0 - student_t_cdf(6.0, 3.0), 4.636_357_446_142_333_7e-3, 1e-10, "t SF(6; 3)");
    close(student_t_two_sided_p(6.0, 3.0), 2.0 * 4.636_357_446_142_333_7e-3, 1e-11, "t two-sided p(6; 3)");
    close(student_t_cdf(1.5, 200.0), 0.932_404_339_386_482_5, 1e-12, "t CDF(1.5; 200)");
    close(student_t_cdf(-5.0, 1e6), 2.866_998_935_445_370_8e-7, 1e-9, "t CDF(-5; 1e6)");
    close(student_t_cdf(-5.0, 1e9), 2.866_516_201_975_814_2e-7, 1e-6, "t CDF(-5; 1e9), as normal");
    close(student_t_cdf(12.0, 2.5), 0.998_581_892_484_960_8, 1e-12, "t CDF(12; 2.5)");
    close(erfc(0.5), 0.479_500_122_186_953_46, 1e-14, "erfc(0.5)");
    close(erfc(3.0), 2.209_049_699_858_544_1e-5, 1e-12, "erfc(3)");
    close(erfc(5.0), 1.537_459_794_428_034_9e-12, 1e-11, "erfc(5)");
    close(erfc(10.0), 2.088_487_583_762_544_8e-45, 1e-10, "erfc(10)");
    close(erfc(-1.0), 1.842_700_792_949_714_9, 1e-14, "erfc(-1)");
    close(1.0 - normal_cdf(4.5), 3.397_673_124_730_060_4e-6, 1e-8, "1 - Phi(4.5)");
    close(normal_two_sided_p(8.0), 2.0 * 6.220_960_574_271_783_9e-16, 1e-10, "normal two-sided p(8)");
    close(normal_cdf(1.96), 0.975_002_104_851_779_6, 1e-14, "Phi(1.96)");
    close(beta_inc(2.5, 3.5, 0.3), 0.296_752_989_295_666_4, 1e-13, "I_0.3(2.5, 3.5)");
    close(beta_inc(100.0, 0.5, 0.99), 0.156_775_865_424_440_8, 1e-11, "I_0.99(100, 0.5)");
    close(beta_inc(0.3, 40.0, 0.001), 0.419_345_000_734_980_6, 1e-12, "I_0.001(0.3, 40)");
    close(gamma_p(0.5, 2.0), 0.954_499_736_103_641_6, 1e-14, "P(0.5, 2)");
    close(gamma_q(30.0, 10.0), 0.999_999_749_004_879_8, 1e-14, "Q(30, 10)");
    close(gamma_p(1000.0, 1010.0), 0.627_678_944_736_994_7, 1e-11, "P(1000, 1010)");
    close(ln_gamma(0.1), 2.252_712_651_734_206, 1e-14, "ln Gamma(0.1)");
    close(ln_gamma(171.5), 709.143_163_030_928_2, 1e-14, "ln Gamma(171.5)");
    close(ln_gamma(1e4), 82_099.717_496_442_38, 1e-14, "ln Gamma(1e4)");
}

#[test]
fn special_functions_match_closed_forms() {
    for i in 1..200 {
        let x = i as f64 * 0.05;
        // Chi-square with 2 dof is the exponential distribution with mean 2.
        close(chi2_cdf(x, 2.0), 1.0 - (-x / 2.0).exp(), 1e-13, "chi2 CDF(x; 2)");
        close(chi2_sf(x, 2.0), (-x / 2.0).exp(), 1e-13, "chi2 SF(x; 2)");
        // Student's t with 1 dof is Cauchy, with 2 dof has an algebraic CDF.
        let t = x - 5.0;
        close(student_t_cdf(t, 1.0), 0.5 + t.atan() / PI, 1e-13, "t CDF(t; 1)");
        close(student_t_cdf(t, 2.0), 0.5 + t / (2.0 * (2.0 + t * t).sqrt()), 1e-13, "t CDF(t; 2)");
        // I_y(a, 1) = y^a and I_y(1, b) = 1 - (1 - y)^b.
        let y = i as f64 / 200.0;
        close(beta_inc(3.7, 1.0, y), y.powf(3.7), 1e-13, "I_y(3.7, 1)");
        close(beta_inc(1.0, 0.6, y), 1.0 - (1.0 - y).powf(0.6), 1e-12, "I_y(1, 0.6)");
        // Huge degrees of freedom: t is normal (past 1e7 dof by definition; the difference is t^4 / (4 dof)).
        close(student_t_cdf(t, 1e8), normal_cdf(t), 1e-14, "t CDF(t; 1e8)");
    }
    for n in 1..20 {
        // Gamma(n) = (n - 1)!
        let factorial: f64 = (1..n).map(f64::from).product();
        close(ln_gamma(f64::from(n)).exp(), factorial, 1e-13, "Gamma(n)");
    }
    close(ln_gamma(0.5), PI.sqrt().ln(), 1e-14, "ln Gamma(1/2)");
    assert_eq!(
        (chi2_cdf(0.0, 3.0), chi2_sf(0.0, 3.0), beta_inc(2.0, 3.0, 0.0), beta_inc(2.0, 3.0, 1.0)),
        (0., 1., 0., 1.)
    );
    // Šidák: n tests at the corrected level have the family rate; for small alpha it is about alpha / n.
    let a = sidak(0.01, 12_288);
    close(1.0 - (1.0 - a).powi(12_288), 0.01, 1e-10, "Šidák family rate");
    close(a, 0.01 / 12_288.0, 6e-3, "Šidák near Bonferroni");
}

/// A synthetic renderer: pixel `i`'s observation is the mean of `spp` draws of an exponential variable (a skewed,
/// render-like distribution) with mean `truth[i]`, plus `bias` in pixels inside `biased`.
fn synthetic_moments(
    truth: &[f32],
    spp: u32,
    batches: u32,
    rng: &mut Pcg32,
    bias: f32,
    biased: impl Fn(usize) -> bool,
) -> PixelMoments {
    synthetic(truth, spp, batches, rng, bias, biased, |rng| -(1.0 - rng.next_f32()).ln())
}

/// As [`synthetic_moments`], with draws `draw() * truth[i]` for a unit-mean `draw`.
fn synthetic(
    truth: &[f32],
    spp: u32,
    batches: u32,
    rng: &mut Pcg32,
    bias: f32,
    biased: impl Fn(usize) -> bool,
    draw: impl Fn(&mut Pcg32) -> f32,
) -> PixelMoments {
    let (w, h) = (32, 24);
    let mut acc = PixelMoments::accumulator(w, h, spp);
    let mut image = vec![0.0f32; truth.len()];
    for _ in 0..batches {
        for (i, v) in image.iter_mut().enumerate() {
            let mut sum = 0.0;
            for _ in 0..spp {
                sum += draw(rng) * truth[i];
            }
            *v = sum / spp as f32 + if biased(i / 3) { bias * truth[i] } else { 0.0 };
        }
        acc.add(&image);
    }
    acc.finish()
}

fn truth() -> Vec<f32> {
    // A gradient, with black (constant) pixels in the first row: zero variance on both sides.
    (0..32 * 24 * 3).map(|i| if i < 32 * 3 { 0.0 } else { 0.05 + (i % 97) as f32 / 40.0 }).collect()
}

#[test]
fn image_test_false_alarm_rate_is_as_stated() {
    // 200 correct "renders" against one reference; each image is 768 pixels x 3 channels at a family rate of 5%,
    // so about 10 should fail. 25 or more would happen with probability 2e-4 if the rate were right (binomial).
    //
    // The reference-variance test is calibrated on skewed (exponential) draws. Welch's test is calibrated only on
    // symmetric (uniform) ones: with 32 test batches of skewed draws, the test side's variance estimate moves with
    // its mean and the statistic's far tail is heavier than Student's t (26 of 200 failed in a trial run), which is
    // why the render tests use the reference-variance test.
    let truth = truth();
    let mut rng = Pcg32::new(11);
    let exponential: fn(&mut Pcg32) -> f32 = |rng| -(1.0 - rng.next_f32()).ln();
    let uniform: fn(&mut Pcg32) -> f32 = |rng| 2.0 * rng.next_f32();
    for (how, draw) in [(Comparison::ReferenceVariance, exponential), (Comparison::Welch, uniform)] {
        let reference = synthetic(&truth, 16, 256, &mut rng, 0.0, |_| false, draw);
        let mut failures = 0;
        for _ in 0..200 {
            let test = synthetic(&truth, 16, 32, &mut rng, 0.0, |_| false, draw);
            let t = ImageTest::compare(&test, &reference, how, 0.05);
            failures += usize::from(!t.passed());
            // p-values of a correct render are uniform on (0, 1]: about half above 1/2.
            let above = t.p.iter().filter(|&&p| p > 0.5).count() as f64 / (t.p.len() - 96) as f64;
            assert!((0.4..0.6).contains(&above), "{how:?}: {above} of the p-values above 1/2");
        }
        assert!((1..25).contains(&failures), "{how:?}: {failures} of 200 correct images failed at a 5% rate");
    }
}

#[test]
fn image_test_finds_a_small_bias_and_writes_error_images() {
    let truth = truth();
    let mut rng = Pcg32::new(12);
    let reference = synthetic_moments(&truth, 16, 256, &mut rng, 0.0, |_| false);
    // 30% too bright in a 4x4 block at (20..24, 10..14): an observation's standard deviation is 25% of the mean
    // (exponential draws, 16 per observation), the difference of a 32-batch mean and a 256-batch mean has 4.7%, so
    // the block stands at 6.4 standard errors per pixel-channel, past the Šidák level's 4.6 in nearly every one.
    let block = |px: usize| (20..24).contains(&(px % 32)) && (10..14).contains(&(px / 32));
    let test = synthetic_moments(&truth, 16, 32, &mut rng, 0.3, block);
    let t = ImageTest::compare(&test, &reference, Comparison::ReferenceVariance, 0.01);
    let failed = t.failed_pixels();
    assert!(failed.len() >= 12 && failed.iter().all(|&px| block(px)), "failed pixels {failed:?}");
    let dir = failure_dir("statistics-self-test");
    let _ = std::fs::remove_dir_all(&dir);
    let panic = std::panic::catch_unwind(|| t.assert_passed("statistics-self-test")).unwrap_err();
    let msg = panic.downcast_ref::<String>().unwrap();
    assert!(msg.contains(&dir.display().to_string()) && msg.contains("pixels differ"), "{msg}");
    for f in ["image.exr", "image.png", "reference.exr", "reference_var.exr", "failed.png", "pvalue.exr"] {
        assert!(dir.join(f).is_file(), "{f} not written");
    }
    let mask = read_exr(&dir.join("failed.exr"), 32, 24).unwrap();
    let marked: Vec<usize> = (0..768).filter(|&px| mask[3 * px] == 1.0).collect();
    assert_eq!(marked, failed);
    // A uniform 2% bias is 0.4 standard errors per pixel, invisible to every pixel's test, but about 11 standard
    // errors of the whole image's mean: the global test finds it.
    let dim = synthetic_moments(&truth, 16, 32, &mut rng, 0.02, |_| true);
    let t = ImageTest::compare(&dim, &reference, Comparison::ReferenceVariance, 0.01);
    assert!(t.failed_pixels().is_empty() && t.global_p.iter().all(|&p| p < 1e-12), "{:?}", t.global_p);
    assert!(!t.passed());
}

#[test]
fn moments_survive_an_exr_round_trip() {
    let truth = truth();
    let mut rng = Pcg32::new(13);
    let m = synthetic_moments(&truth, 4, 8, &mut rng, 0.0, |_| false);
    let dir = std::env::temp_dir().join(format!("raystream-moments-{}", std::process::id()));
    m.save(&dir, "synthetic", serde_json::json!({"by": "tests/statistics.rs"})).unwrap();
    let back = PixelMoments::load(&dir, "synthetic").unwrap();
    assert_eq!((back.width, back.height, back.batches, back.spp_per_batch), (32, 24, 8, 4));
    for (a, b) in back.mean.iter().zip(&m.mean).chain(back.var.iter().zip(&m.var)) {
        assert_eq!(*a, *b as f32 as f64);
    }
    // The whole-image moments go through JSON, which keeps 15-16 digits.
    for (a, b) in back.global_mean.iter().zip(&m.global_mean).chain(back.global_var.iter().zip(&m.global_var)) {
        close(*a, *b, 1e-14, "whole-image moment after the round trip");
    }
    let err = PixelMoments::load(&dir, "missing").unwrap_err();
    assert!(err.contains("missing.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Uniform on the sphere.
fn uniform_sphere(u: [f64; 2]) -> [f64; 3] {
    let z = 1.0 - 2.0 * u[0];
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u[1];
    [r * phi.cos(), r * phi.sin(), z]
}

/// Cosine-weighted on the upper hemisphere (Malley: a uniform disk point lifted).
fn cosine_hemisphere(u: [f64; 2]) -> [f64; 3] {
    let r = u[0].sqrt();
    let phi = 2.0 * PI * u[1];
    [r * phi.cos(), r * phi.sin(), (1.0 - u[0]).max(0.0).sqrt()]
}

#[test]
fn chi2_accepts_correct_samplers() {
    let t = Chi2Test { test_count: 3, ..Chi2Test::new(Domain::Sphere) };
    t.run(|u| Some(uniform_sphere(u)), |_| 1.0 / (4.0 * PI)).assert_passed("chi2-uniform-sphere");
    let o = t.run(|u| Some(cosine_hemisphere(u)), |d| d[2].max(0.0) / PI);
    o.assert_passed("chi2-cosine-hemisphere");
    assert!(o.dof > 2000, "only {} degrees of freedom", o.dof);
    // Half the samples fail: the histogram and the pdf both integrate to 1/2.
    let half = t.run(|u| (u[0] < 0.5).then(|| uniform_sphere([2.0 * u[0], u[1]])), |_| 0.5 / (4.0 * PI));
    half.assert_passed("chi2-half-failed");
    // The triangle's edge x + y = 1 crosses cells diagonally, where Simpson's rule is only first-order accurate:
    // 41 points per side keep the expected counts right to well below the counts' noise.
    let plane = Chi2Test { res: 40, ires: 41, ..Chi2Test::new(Domain::Plane { x0: 0.0, x1: 1.0, y0: 0.0, y1: 1.0 }) };
    // The triangle (0,0) (1,0) (0,1) by the classic square-root map, pdf 2 inside.
    let tri = |u: [f64; 2]| {
        let s = u[0].sqrt();
        Some([1.0 - s, u[1] * s, 0.0])
    };
    plane.run(tri, |p| if p[0] + p[1] <= 1.0 { 2.0 } else { 0.0 }).assert_passed("chi2-triangle");
}

#[test]
fn chi2_rejects_wrong_samplers() {
    let t = Chi2Test::new(Domain::Sphere);
    // Cosine samples judged against the uniform hemisphere's pdf.
    let o = t.run(|u| Some(cosine_hemisphere(u)), |d| if d[2] >= 0.0 { 1.0 / (2.0 * PI) } else { 0.0 });
    assert!(o.problem.is_none() && o.p_value < 1e-100, "p = {:e}", o.p_value);
    // A 1% distortion (z -> z^1.02 on the uniform hemisphere) is found with a million samples.
    let o = t.run(
        |u| {
            let d = uniform_sphere([0.5 * u[0], u[1]]);
            let s = d[2].powf(1.02);
            let r = (1.0 - s * s).sqrt() / (1.0 - d[2] * d[2]).sqrt().max(1e-12);
            Some([d[0] * r, d[1] * r, s])
        },
        |d| if d[2] >= 0.0 { 1.0 / (2.0 * PI) } else { 0.0 },
    );
    assert!(!o.passed() && o.problem.is_none(), "p = {:e}", o.p_value);
    // Every failure condition of Mitsuba's harness, with its reason.
    let reason = |o: Chi2Outcome| o.problem.unwrap_or_else(|| format!("p = {}", o.p_value));
    let r = reason(t.run(|u| Some([uniform_sphere(u)[0] * 1.1, 0.0, 0.0]), |_| 1.0 / (4.0 * PI)));
    assert!(r.contains("outside the domain"), "{r}");
    let r = reason(t.run(|_| Some([f64::NAN, 0.0, 1.0]), |_| 1.0 / (4.0 * PI)));
    assert!(r.contains("outside the domain"), "{r}");
    let r = reason(t.run(|u| Some(uniform_sphere(u)), |_| -1.0));
    assert!(r.contains("negative"), "{r}");
    let r = reason(t.run(|u| Some(uniform_sphere(u)), |_| 1.2 / (4.0 * PI)));
    assert!(r.contains("exceeds 1.1"), "{r}");
    let r = reason(t.run(|u| Some(uniform_sphere(u)), |d| if d[2] > 0.0 { 1.0 / (2.0 * PI) } else { 0.0 }));
    assert!(r.contains("integrates to 0"), "{r}");
    let few = Chi2Test { samples: 3, ..Chi2Test::new(Domain::Sphere) };
    let r = reason(few.run(|u| Some(uniform_sphere(u)), |_| 1.0 / (4.0 * PI)));
    assert!(r.contains("degree"), "{r}");
    // The failure message names the folder with both histograms.
    let o = t.run(|u| Some(cosine_hemisphere(u)), |d| if d[2] >= 0.0 { 1.0 / (2.0 * PI) } else { 0.0 });
    let panic = std::panic::catch_unwind(|| o.assert_passed("chi2-self-test")).unwrap_err();
    let msg = panic.downcast_ref::<String>().unwrap();
    let dir = failure_dir("chi2-self-test");
    assert!(msg.contains(&dir.display().to_string()), "{msg}");
    assert!(dir.join("observed.png").is_file() && dir.join("expected.exr").is_file());
}
