//! Sampling and evaluating the glossy scattering functions: the normalised modified Phong lobe of
//! [`Glossy`](crate::scene::Glossy) materials and the rough dielectric of Walter et al. 2007 with the Phong
//! microfacet distribution. Pure functions of directions and two uniform numbers, so the shade stage can apply
//! them per material group and the tests can check them against their densities.
//!
//! Conventions: `n` is the unit shading normal on the side the ray comes from; `wo` is the unit direction back
//! towards where the ray came from (`-d`), `wi` the sampled unit direction of the child ray.

use std::f32::consts::PI;

use glam::Vec3;

/// An orthonormal basis `(t, b)` completing the unit vector `n` (Duff et al. 2017, "Building an Orthonormal Basis,
/// Revisited"), continuous except across `n.z = 0` sign changes.
#[inline]
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3::new(b, sign + n.y * n.y * a, -n.y))
}

/// The unit direction at angle `acos(cos_theta)` from `axis` and azimuth `2 pi v` about it.
#[inline]
fn around(axis: Vec3, cos_theta: f32, v: f32) -> Vec3 {
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let (t, b) = basis(axis);
    let (s, c) = (2.0 * PI * v).sin_cos();
    (sin_theta * c) * t + (sin_theta * s) * b + cos_theta * axis
}

/// A direction sampled from the Phong lobe `(ns + 1) / (2 pi) cos^ns(alpha)` about the unit `axis` (the mirror
/// direction), `alpha` the angle from it: `cos alpha = u^(1 / (ns + 1))`, azimuth `2 pi v`.
#[inline]
pub fn sample_phong_lobe(axis: Vec3, ns: f32, u: f32, v: f32) -> Vec3 {
    // 1 - u keeps u = 0 (which Sobol' point 0 may give) off the lobe's rim, where cos alpha would be 0.
    around(axis, (1.0 - u).powf(1.0 / (ns + 1.0)), v)
}

/// The density per unit solid angle of [`sample_phong_lobe`] at a direction making `cos_alpha` with the axis.
#[inline]
pub fn phong_lobe_pdf(ns: f32, cos_alpha: f32) -> f32 {
    if cos_alpha <= 0.0 {
        0.0
    } else {
        (ns + 1.0) / (2.0 * PI) * cos_alpha.powf(ns)
    }
}

/// The weight `f cos(theta) / pdf` of a lobe sample for albedo `ks`: `ks (ns + 2) / (ns + 1) cos(theta)`, with
/// `cos_theta` the sampled direction's cosine to the normal (0 below the surface: the sample is lost, as the
/// horizon clips the lobe).
#[inline]
pub fn phong_lobe_weight(ks: Vec3, ns: f32, cos_theta: f32) -> Vec3 {
    ks * ((ns + 2.0) / (ns + 1.0) * cos_theta.max(0.0))
}

/// The Phong microfacet distribution `D(m) = (a + 2) / (2 pi) cos^a(theta_m)` (Walter et al. 2007, eq. 30).
#[inline]
pub fn microfacet_d(a: f32, cos_m: f32) -> f32 {
    if cos_m <= 0.0 {
        0.0
    } else {
        (a + 2.0) / (2.0 * PI) * cos_m.powf(a)
    }
}

/// A microfacet normal sampled with density `D(m) |cos theta_m|` about the unit normal `n`:
/// `cos theta_m = u^(1 / (a + 2))`, azimuth `2 pi v`.
#[inline]
pub fn sample_microfacet(n: Vec3, a: f32, u: f32, v: f32) -> Vec3 {
    around(n, (1.0 - u).powf(1.0 / (a + 2.0)), v)
}

/// Smith's masking term `G1(v, m)` for the Phong distribution of exponent `a`, by the rational fit of the
/// Beckmann one with `a' = sqrt(0.5 a + 1) / tan(theta_v)` (Walter et al. 2007, eqs. 27 and 32); 0 where `v` sees
/// the back of the microfacet.
#[inline]
pub fn smith_g1(a: f32, v: Vec3, m: Vec3, n: Vec3) -> f32 {
    let (vm, vn) = (v.dot(m), v.dot(n));
    if vm * vn <= 0.0 {
        return 0.0;
    }
    let cos = vn.abs().min(1.0);
    let tan = (1.0 - cos * cos).max(0.0).sqrt() / cos;
    if tan == 0.0 {
        return 1.0;
    }
    let x = (0.5 * a + 1.0).sqrt() / tan;
    if x >= 1.6 {
        1.0
    } else {
        (3.535 * x + 2.181 * x * x) / (1.0 + 2.276 * x + 2.577 * x * x)
    }
}

/// The weight of a child through a microfacet `m` sampled by [`sample_microfacet`], before Fresnel:
/// `|wo . m| G(wo, wi, m) / (|wo . n| |m . n|)` (Walter et al. 2007, eq. 41), the same for reflection and
/// transmission. It is not clamped: at grazing angles it can exceed 1, as it should.
#[inline]
pub fn microfacet_weight(a: f32, wo: Vec3, wi: Vec3, m: Vec3, n: Vec3) -> f32 {
    let g = smith_g1(a, wo, m, n) * smith_g1(a, wi, m, n);
    let denom = wo.dot(n).abs() * m.dot(n).abs();
    if g == 0.0 || denom == 0.0 {
        0.0
    } else {
        wo.dot(m).abs() * g / denom
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{sample_2d, Dimension, PathKey};

    fn samples(n: u32) -> impl Iterator<Item = (f32, f32)> {
        (0..n).map(|i| sample_2d(3, i, PathKey::ROOT, Dimension::Bounce))
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(0.3, -0.4, 0.866).normalize(), Vec3::new(1e-8, 0.0, -1.0)] {
            let n = n.normalize();
            let (t, b) = basis(n);
            for (x, y) in [(t, b), (t, n), (b, n)] {
                assert!(x.dot(y).abs() < 1e-6, "{n}: {x} . {y}");
            }
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
        }
    }

    /// The lobe's samples have the density it claims: the mean of `g / pdf` over samples is the integral of `g`,
    /// for `g` the cosine power itself (giving `2 pi / (ns + 1)`) and its mean direction is the axis.
    #[test]
    fn phong_lobe_samples_match_its_density_and_centre_on_the_axis() {
        let axis = Vec3::new(0.2, 0.3, 0.9).normalize();
        for ns in [1.0f32, 10.0, 256.0] {
            let n = 1 << 14;
            let (mut integral, mut mean) = (0.0f64, Vec3::ZERO);
            for (u, v) in samples(n) {
                let d = sample_phong_lobe(axis, ns, u, v);
                assert!((d.length() - 1.0).abs() < 1e-5);
                let c = d.dot(axis);
                integral += f64::from(c.max(0.0).powf(ns) / phong_lobe_pdf(ns, c));
                mean += d;
            }
            let exact = 2.0 * std::f64::consts::PI / f64::from(ns + 1.0);
            assert!((integral / f64::from(n) - exact).abs() < 1e-3 * exact, "ns {ns}: {integral} vs {exact}");
            let mean = mean / n as f32;
            assert!(mean.normalize().dot(axis) > 0.99999, "ns {ns}: mean direction {mean}");
            // Its length is E[cos alpha] = (ns + 1) / (ns + 2).
            assert!((mean.length() - (ns + 1.0) / (ns + 2.0)).abs() < 2e-3, "ns {ns}: {}", mean.length());
        }
    }

    /// At normal incidence the normalised lobe reflects exactly `ks`: the mean lobe weight is 1 for `ks = 1`
    /// (drt-notes, "Phong lobe energy"), for n = 1, 10 and 256.
    #[test]
    fn phong_lobe_albedo_at_normal_incidence_is_ks() {
        for ns in [1.0f32, 10.0, 256.0] {
            let n = 1 << 14;
            let sum: f64 = samples(n)
                .map(|(u, v)| {
                    let d = sample_phong_lobe(Vec3::Z, ns, u, v);
                    f64::from(phong_lobe_weight(Vec3::ONE, ns, d.z).x)
                })
                .sum();
            assert!((sum / f64::from(n) - 1.0).abs() < 2e-3, "ns {ns}: albedo {}", sum / f64::from(n));
        }
    }

    /// `D(m) cos theta_m` integrates to 1 (the projected microfacet area is the macro surface's), checked by
    /// uniform hemisphere sampling, and sampled normals follow it: their mean cosine is
    /// `integral of D cos^2 = (a + 2) / (a + 3)`.
    #[test]
    fn microfacet_distribution_is_normalised_and_sampled_by_its_density() {
        for a in [0.0f32, 8.0, 48.0, 200.0] {
            let n = 1 << 14;
            let (mut projected, mut mean_cos) = (0.0f64, 0.0f64);
            for (u, v) in samples(n) {
                let cos = 1.0 - u; // uniform over the hemisphere: pdf 1 / (2 pi)
                projected += f64::from(microfacet_d(a, cos) * cos) * 2.0 * std::f64::consts::PI;
                let m = sample_microfacet(Vec3::Z, a, u, v);
                assert!((m.length() - 1.0).abs() < 1e-5 && m.z > 0.0);
                mean_cos += f64::from(m.z);
            }
            let projected = projected / f64::from(n);
            // Uniform sampling of a sharp lobe is noisy: a looser bound for the sharp ones.
            let tol = if a > 40.0 { 0.05 } else { 0.01 };
            assert!((projected - 1.0).abs() < tol, "a {a}: integral of D cos = {projected}");
            let exact = f64::from(a + 2.0) / f64::from(a + 3.0);
            let mean_cos = mean_cos / f64::from(n);
            assert!((mean_cos - exact).abs() < 1e-3 * exact, "a {a}: mean cosine {mean_cos} against {exact}");
        }
    }

    #[test]
    fn masking_is_one_head_on_and_falls_to_zero_at_grazing() {
        let a = 20.0;
        assert_eq!(smith_g1(a, Vec3::Z, Vec3::Z, Vec3::Z), 1.0);
        let grazing = Vec3::new(1.0, 0.0, 0.01).normalize();
        let g = smith_g1(a, grazing, Vec3::Z, Vec3::Z);
        assert!(g > 0.0 && g < 0.2, "{g}");
        // Below the surface and on the facet's back side: a transmitted direction is masked like a reflected one.
        assert_eq!(smith_g1(a, -Vec3::Z, Vec3::Z, Vec3::Z), 1.0);
        let (v, m) = (Vec3::new(1.0, 0.0, 0.2).normalize(), Vec3::new(-1.0, 0.0, 0.1).normalize());
        assert_eq!(smith_g1(a, v, m, Vec3::Z), 0.0, "the back of the microfacet");
        // Head on through a facet equal to the normal, the weight is exactly G = 1.
        assert_eq!(microfacet_weight(a, Vec3::Z, -Vec3::Z, Vec3::Z, Vec3::Z), 1.0);
    }
}
