//! Each distribution effect converges to the right answer on an analytic case (issue 9 §6; formulas in
//! ../shared/docs/drt-notes.md §4):
//!
//! - the irradiance from an unoccluded area light equals pi L times the point-to-polygon form factor (Lambert's
//!   formula, itself checked against Siegel & Howell's rectangle and the coaxial disk);
//! - a thin lens blurs a point off the plane of focus into its circle of confusion, and keeps points on the plane
//!   sharp;
//! - a glossy lobe under a uniform background reflects its albedo (exactly `ks` at normal incidence);
//! - smooth and rough glass in a uniform background (a furnace) conserve energy with Fresnel.
//!
//! **How a render becomes a statistic.** The camera's field of view is a hundredth of a degree, so every pixel
//! sees the same point of the scene: the pixels are independent estimates of one value (their random numbers are
//! scrambled per pixel, ../shared/docs/drt-notes.md §2), and their mean and standard error give a z-test against
//! the analytic value. Each z-test is two-sided at `Z_CRIT` = 4.9 (false-alarm rate 1e-6 per test, about 3e-5 for
//! the whole file). Each test also requires the standard error to be small (a fraction of a percent), so that
//! passing means agreement, not noise.

use std::f64::consts::PI;
use std::path::Path;

use glam::DVec3;
use raystream::policy::Policy;
use raystream::render::{RenderOptions, Renderer};
use raystream::scene::Scene;

/// Two-sided critical value for a per-test false-alarm rate of 1e-6.
const Z_CRIT: f64 = 4.89;

fn scene(toml: &str) -> Scene {
    Scene::from_toml_str(toml, Path::new("tests/drt_convergence.rs")).unwrap_or_else(|e| panic!("{e}\n{toml}"))
}

/// Renders `scene` and returns every pixel's red, green and blue values.
fn render(scene: &Scene) -> Vec<[f64; 3]> {
    let out = Renderer::new(scene).unwrap().render(&Policy::RayType, &RenderOptions::default()).unwrap();
    out.image.rgb.chunks(3).map(|c| [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])]).collect()
}

/// Mean and standard error of the mean of one channel over all pixels.
fn mean_and_error(pixels: &[[f64; 3]], channel: usize) -> (f64, f64) {
    let n = pixels.len() as f64;
    let mean = pixels.iter().map(|p| p[channel]).sum::<f64>() / n;
    let var = pixels.iter().map(|p| (p[channel] - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Asserts that the pixels (all seeing one point) average to `want` within `Z_CRIT` standard errors, and that the
/// standard error is below `max_rel` of `want` (so the test has the power to see a bias of a few `max_rel`).
/// `known_bias` is a deterministic error the estimator is allowed (ray-tree attenuation's cut paths), added to the
/// tolerance before dividing by the standard error.
fn assert_mean(pixels: &[[f64; 3]], want: f64, known_bias: f64, max_rel: f64, what: &str) {
    for c in 0..3 {
        let (mean, se) = mean_and_error(pixels, c);
        let off = mean - want;
        let z = off.signum() * (off.abs() - known_bias).max(0.0) / se.max(1e-12);
        assert!(
            z.abs() < Z_CRIT,
            "{what}, channel {c}: mean {mean:.6} against {want:.6} is {z:.2} standard errors ({se:.2e}) off"
        );
        assert!(se < max_rel * want, "{what}: standard error {se:.2e} is too large to test {want:.6}");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Form factors.

/// The point-to-polygon form factor from `x` with unit normal `n` (Lambert's formula; Stark, UUCS-00-012):
/// `|sum_i theta_i (n . gamma_i)| / (2 pi)`. The polygon must lie wholly above the tangent plane of `x`.
fn lambert_form_factor(x: DVec3, n: DVec3, polygon: &[DVec3]) -> f64 {
    let u: Vec<DVec3> = polygon.iter().map(|&v| (v - x).normalize()).collect();
    let mut sum = 0.0;
    for i in 0..u.len() {
        let (a, b) = (u[i], u[(i + 1) % u.len()]);
        let theta = a.dot(b).clamp(-1.0, 1.0).acos();
        sum += theta * n.dot(a.cross(b).normalize());
    }
    sum.abs() / (2.0 * PI)
}

/// Siegel & Howell: an `a x b` rectangle parallel to the receiver at height `c`, receiver under one corner.
fn rectangle_corner_form_factor(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

#[test]
fn lambert_form_factor_matches_closed_forms() {
    let up = DVec3::Y;
    // Siegel & Howell's rectangle, with drt-notes' reference values.
    assert!((rectangle_corner_form_factor(1.0, 2.0, 1.5) - 0.122360).abs() < 5e-7);
    assert!((4.0 * rectangle_corner_form_factor(1.0, 1.0, 1.0) - 0.554126).abs() < 5e-7);
    let rect = |x0: f64, z0: f64, a: f64, b: f64, h: f64| {
        [DVec3::new(x0, h, z0), DVec3::new(x0 + a, h, z0), DVec3::new(x0 + a, h, z0 + b), DVec3::new(x0, h, z0 + b)]
    };
    let f = lambert_form_factor(DVec3::ZERO, up, &rect(0.0, 0.0, 1.0, 2.0, 1.5));
    assert!((f - 0.122360).abs() < 5e-7, "{f}");
    let f = lambert_form_factor(DVec3::ZERO, up, &rect(-1.0, -1.0, 2.0, 2.0, 1.0));
    assert!((f - 0.554126).abs() < 5e-7, "{f}");
    // Winding does not matter; the quarter-infinite plane tends to 1/4.
    let mut r = rect(0.0, 0.0, 1.0, 2.0, 1.5);
    r.reverse();
    assert!((lambert_form_factor(DVec3::ZERO, up, &r) - 0.122360).abs() < 5e-7);
    assert!((lambert_form_factor(DVec3::ZERO, up, &rect(0.0, 0.0, 1e5, 1e5, 1.0)) - 0.25).abs() < 1e-5);
    // A 2048-gon tends to the coaxial disk R^2 / (R^2 + h^2), and a tilted receiver takes a cos factor.
    let (radius, h) = (0.7, 1.3);
    let disk: Vec<DVec3> = (0..2048)
        .map(|i| {
            let phi = 2.0 * PI * i as f64 / 2048.0;
            DVec3::new(radius * phi.cos(), h, radius * phi.sin())
        })
        .collect();
    let want = radius * radius / (radius * radius + h * h);
    assert!((lambert_form_factor(DVec3::ZERO, up, &disk) - want).abs() < 1e-5 * want);
    let tilt = 0.3f64;
    let n = DVec3::new(tilt.sin(), tilt.cos(), 0.0);
    let small: Vec<DVec3> = disk.iter().map(|p| DVec3::new(p.x * 0.01, 100.0, p.z * 0.01)).collect();
    let ratio = lambert_form_factor(DVec3::ZERO, n, &small) / lambert_form_factor(DVec3::ZERO, up, &small);
    assert!((ratio - tilt.cos()).abs() < 1e-6, "{ratio}");
}

/// A diffuse floor (y = 0, albedo `KD`) seen at the origin by a camera with a tiny field of view, `light` added as
/// TOML. Every pixel's value is `KD / pi` times the irradiance at the origin.
fn irradiance_scene(light: &str, samples: u32) -> Scene {
    scene(&format!(
        r#"
        [camera]
        eye = [0.35, 0.45, 0.25]
        look_at = [0, 0, 0]
        fov_y = 0.01
        [image]
        width = 48
        height = 48
        spp = 64
        [render]
        light_samples = {samples}
        [materials.floor]
        type = "diffuse"
        kd = {KD}
        [[quad]]
        origin = [-50, 0, -50]
        u = [0, 0, 100]
        v = [100, 0, 0]
        material = "floor"
        {light}
        "#
    ))
}

const KD: f64 = 0.8;

#[test]
fn area_light_irradiance_converges_to_the_form_factor() {
    let radiance = 2.5;
    let origin = DVec3::ZERO;
    // (name, TOML of the light, its polygon, light_samples). Quads face down (u x v = -y).
    let quad = |o: [f64; 3], u: [f64; 3], v: [f64; 3]| {
        let (o, u, v) = (DVec3::from(o), DVec3::from(u), DVec3::from(v));
        let toml = format!(
            "[[light]]\ntype = \"quad\"\norigin = [{}, {}, {}]\nu = [{}, {}, {}]\nv = [{}, {}, {}]\nradiance = {radiance}\n",
            o.x, o.y, o.z, u.x, u.y, u.z, v.x, v.y, v.z
        );
        (toml, vec![o, o + u, o + u + v, o + v])
    };
    let mut cases = Vec::new();
    // The 2x2 square centred 1 above: F = 0.554126.
    let (t, p) = quad([-1.0, 1.0, -1.0], [2.0, 0.0, 0.0], [0.0, 0.0, 2.0]);
    cases.push(("square above", t, p, 1, Some(0.554126)));
    // Siegel & Howell's 1x2 rectangle at 1.5, receiver under a corner: F = 0.122360.
    let (t, p) = quad([0.0, 1.5, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0]);
    cases.push(("rectangle over a corner", t.clone(), p.clone(), 1, Some(0.122360)));
    // The same with four shadow rays per hit: the branching changes the noise, not the answer.
    cases.push(("rectangle, 4 light samples", t, p, 4, Some(0.122360)));
    // A tilted parallelogram off to the side, by Lambert's formula only.
    let (t, p) = quad([0.4, 0.8, -0.6], [0.9, 0.3, 0.1], [-0.2, 0.5, 0.8]);
    cases.push(("tilted parallelogram", t, p, 1, None));
    // A triangle emitter (facing down: (p1 - p0) x (p2 - p0) = -y).
    let tri = [DVec3::new(-0.5, 0.7, 0.2), DVec3::new(0.1, 1.1, -0.8), DVec3::new(0.9, 0.9, 0.4)];
    assert!((tri[1] - tri[0]).cross(tri[2] - tri[0]).y < 0.0);
    let t = format!(
        "[[light]]\ntype = \"triangle\"\ncorners = [[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]]\nradiance = {radiance}\n",
        tri[0].x, tri[0].y, tri[0].z, tri[1].x, tri[1].y, tri[1].z, tri[2].x, tri[2].y, tri[2].z
    );
    cases.push(("triangle", t, tri.to_vec(), 1, None));
    for (name, toml, polygon, samples, closed_form) in cases {
        let f = lambert_form_factor(origin, DVec3::Y, &polygon);
        if let Some(want) = closed_form {
            assert!((f - want).abs() < 5e-7, "{name}: Lambert {f} against {want}");
        }
        // E = pi L F, and a diffuse surface of albedo KD reflects KD E / pi = KD L F.
        let pixels = render(&irradiance_scene(&toml, samples));
        assert_mean(&pixels, KD * radiance * f, 0.0, 4e-3, name);
    }
}

#[test]
fn sphere_light_irradiance_matches_its_facets() {
    // A sphere light is flat facets; its irradiance is the sum of Lambert's formula over the facets facing the
    // receiver (a convex emitter's projected solid angle is its silhouette's). With many facets it tends to the
    // true sphere's (R / d)^2 seen along the normal.
    let toml =
        "[[light]]\ntype = \"sphere\"\ncenter = [0.2, 1.6, -0.1]\nradius = 0.5\nsubdivisions = 3\nradiance = 3\n";
    let s = irradiance_scene(toml, 1);
    let origin = DVec3::ZERO;
    let light = s.materials.iter().position(|m| m.name == "light 1").expect("the sphere light's material");
    let mut f = 0.0;
    let mut facets = 0;
    for i in 0..s.geometry.len() {
        if s.geometry.material_of[i] as usize != light {
            continue;
        }
        let [a, b, c] = s.geometry.triangle(i).map(|p| p.as_dvec3());
        facets += 1;
        // One-sided, emitting outward: only facets whose front faces the origin light it.
        if (b - a).cross(c - a).dot(origin - a) > 0.0 {
            f += lambert_form_factor(origin, DVec3::Y, &[a, b, c]);
        }
    }
    assert_eq!(facets, 20 * 4usize.pow(3));
    let exact_sphere = {
        let c = DVec3::new(0.2, 1.6, -0.1);
        // A sphere's form factor from a point whose normal makes angle t with the direction to the centre (the
        // sphere wholly above the horizon): (R/d)^2 cos t.
        (0.5 / c.length()).powi(2) * (c.y / c.length())
    };
    assert!(f < exact_sphere && f > 0.97 * exact_sphere, "facets {f} against the sphere {exact_sphere}");
    assert_mean(&render(&s), KD * 3.0 * f, 0.0, 6e-3, "sphere light");
}

// ---------------------------------------------------------------------------------------------------------------
// Thin lens.

/// A camera at the origin looking down -z through a thin lens focused at `FOCUS`, a black background, and one
/// small square emitter of side `side` centred on the axis at depth `depth`, facing the camera.
fn lens_scene(aperture: f64, depth: f64, side: f64, spp: u32) -> Scene {
    let h = side / 2.0;
    scene(&format!(
        r#"
        [camera]
        eye = [0, 0, 0]
        look_at = [0, 0, -1]
        fov_y = {FOV}
        aperture = {aperture}
        focus_distance = {FOCUS}
        [image]
        width = {RES}
        height = {RES}
        spp = {spp}
        [[light]]
        type = "quad"
        origin = [{x0}, {x0}, {z}]
        u = [{side}, 0, 0]
        v = [0, {side}, 0]
        radiance = 1
        "#,
        x0 = -h + 0.013 * side, // off the pixel grid's symmetry a little
        z = -depth,
    ))
}

const FOV: f64 = 20.0;
const FOCUS: f64 = 5.0;
const RES: u32 = 80;

/// Pixel size on the plane of focus.
fn pixel_on_focus_plane() -> f64 {
    2.0 * FOCUS * (FOV.to_radians() / 2.0).tan() / f64::from(RES)
}

/// Total, centroid and second central moment (about the centroid, summed over both axes) of an image's red
/// channel, in pixels.
fn moments(pixels: &[[f64; 3]]) -> (f64, [f64; 2], f64) {
    let w = RES as usize;
    let total: f64 = pixels.iter().map(|p| p[0]).sum();
    let mut c = [0.0; 2];
    for (i, p) in pixels.iter().enumerate() {
        c[0] += p[0] * ((i % w) as f64 + 0.5);
        c[1] += p[0] * ((i / w) as f64 + 0.5);
    }
    c = c.map(|v| v / total);
    let m2 = pixels
        .iter()
        .enumerate()
        .map(|(i, p)| p[0] * (((i % w) as f64 + 0.5 - c[0]).powi(2) + ((i / w) as f64 + 0.5 - c[1]).powi(2)))
        .sum::<f64>()
        / total;
    (total, c, m2)
}

/// The second central moment, in pixels^2, of the pixel coverage of the interval `[edge, edge + side]` (pixel
/// `i` covering `[i, i + 1]`, its value at its centre `i + 0.5`).
fn coverage_moment(edge: f64, side: f64) -> f64 {
    let cover: Vec<(f64, f64)> = (0..RES)
        .map(|i| (f64::from(i) + 0.5, ((f64::from(i) + 1.0).min(edge + side) - f64::from(i).max(edge)).max(0.0)))
        .collect();
    let total: f64 = cover.iter().map(|c| c.1).sum();
    let mean = cover.iter().map(|c| c.0 * c.1).sum::<f64>() / total;
    cover.iter().map(|c| c.1 * (c.0 - mean).powi(2)).sum::<f64>() / total
}

#[test]
fn thin_lens_blurs_into_the_circle_of_confusion() {
    // A square 3 pixels wide (in its pinhole image) at depth 10, the lens focused at 5: the circle of confusion on
    // the plane of focus has radius (A/2) |z - z_f| / z (pbrt's thin lens; drt-notes §4). The blurred image is the
    // square's pinhole image convolved with that disk (and each pixel's box), so second moments add:
    // m2 = r^2 / 2 (disk) + s^2 / 6 (square) + 1 / 6 (pixel box), in pixels^2.
    let (depth, px) = (10.0, pixel_on_focus_plane());
    let side_px = 3.0;
    let side = side_px * px * depth / FOCUS;
    let pinhole = moments(&render(&lens_scene(0.0, depth, side, 64)));
    // The pinhole image is the square's pixel coverage; its second moment depends on where the edges fall in the
    // pixels (from 4/3 to 11/6 for a 3-pixel square), so it is checked against the coverage itself. The square's
    // left edge is at 40 - 1.5 + 0.039 pixels (the 1.3% offset of `lens_scene`), and the vertical moment equals
    // the horizontal one by symmetry.
    let coverage_m2 = 2.0 * coverage_moment(f64::from(RES) / 2.0 - side_px / 2.0 + 0.013 * side_px, side_px);
    assert!((pinhole.2 - coverage_m2).abs() < 0.01 * coverage_m2, "pinhole m2 {} vs {coverage_m2}", pinhole.2);
    // Blurred, the image is smooth at the pixel scale and its pixels' moment is the continuous one's plus the
    // pixel box's 1/12 per axis.
    let want_pinhole = side_px * side_px / 6.0 + 1.0 / 6.0;
    for aperture in [0.25, 0.5] {
        let r_px = aperture / 2.0 * (depth - FOCUS) / depth / px;
        let lens = moments(&render(&lens_scene(aperture, depth, side, 256)));
        let r_measured = (2.0 * (lens.2 - want_pinhole)).sqrt();
        // 2%: the disk's edge pixels are Monte Carlo estimates, and the moment of a sampled disk differs from the
        // continuous one by the grid's discretisation, well below this for radii of 3-6 pixels.
        assert!(
            (r_measured - r_px).abs() < 0.02 * r_px,
            "aperture {aperture}: circle of confusion {r_measured:.3} px, formula {r_px:.3} px"
        );
        // The blur moves no light: same total, same centre.
        assert!((lens.0 - pinhole.0).abs() < 0.01 * pinhole.0, "total {} vs {}", lens.0, pinhole.0);
        assert!((lens.1[0] - pinhole.1[0]).abs() < 0.05 && (lens.1[1] - pinhole.1[1]).abs() < 0.05);
    }
}

#[test]
fn thin_lens_keeps_the_plane_of_focus_sharp() {
    // The same square on the plane of focus: every lens position sees it at the same image point, so with the
    // lens open the image is the pinhole image, pixel for pixel, up to noise.
    let px = pixel_on_focus_plane();
    let side = 3.0 * px;
    let pinhole = render(&lens_scene(0.0, FOCUS, side, 64));
    let lens = render(&lens_scene(0.5, FOCUS, side, 64));
    let (p, l) = (moments(&pinhole), moments(&lens));
    assert!((l.2 - p.2).abs() < 0.03 * p.2, "second moment {} with the lens, {} without", l.2, p.2);
    assert!((l.0 - p.0).abs() < 0.01 * p.0);
    // No light outside the square's 5x5 pixel neighbourhood.
    let lit: Vec<usize> = (0..lens.len()).filter(|&i| lens[i][0] > 0.0).collect();
    let (cx, cy) = (p.1[0] as i64, p.1[1] as i64);
    for i in lit {
        let (x, y) = ((i % RES as usize) as i64, (i / RES as usize) as i64);
        assert!((x - cx).abs() <= 2 && (y - cy).abs() <= 2, "pixel ({x}, {y}) is lit, centre ({cx}, {cy})");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Glossy reflection.

/// The albedo of the normalised modified Phong lobe `(n + 2) / (2 pi) cos^n(alpha)` for incidence `theta` from the
/// normal: the lobe's integral of cos(theta_o) over the upper hemisphere (the part below is lost), by quadrature
/// in the lobe's frame around the mirror direction.
fn phong_albedo(n: f64, theta: f64) -> f64 {
    phong_albedo_within(n, theta, |_| true)
}

/// The part of [`phong_albedo`] that leaves in the directions `inside` accepts.
fn phong_albedo_within(n: f64, theta: f64, inside: impl Fn(DVec3) -> bool) -> f64 {
    let r = DVec3::new(theta.sin(), theta.cos(), 0.0); // the mirror direction, the normal being +y
    let (t, b) = (DVec3::new(theta.cos(), -theta.sin(), 0.0), DVec3::Z);
    let (na, np) = (4000, 400);
    // cos(alpha) = c, from 0 to 1: the lobe is (n + 2) / (2 pi) c^n dc dphi; midpoint rule in c^(n+1) so that the
    // points follow the lobe's mass.
    let mut sum = 0.0;
    for i in 0..na {
        let u = (i as f64 + 0.5) / na as f64; // u = c^(n+1), uniform in the lobe's mass
        let c = u.powf(1.0 / (n + 1.0));
        let s = (1.0 - c * c).max(0.0).sqrt();
        for j in 0..np {
            let phi = 2.0 * PI * (j as f64 + 0.5) / np as f64;
            let w = c * r + s * (phi.cos() * t + phi.sin() * b);
            if inside(w) {
                sum += w.y.max(0.0);
            }
        }
    }
    // The lobe's density in u is (n + 2) / (n + 1) per unit u and 2 pi.
    (n + 2.0) / (n + 1.0) * sum / (na * np) as f64
}

/// A camera at `eye` looking at the origin of a large glossy floor (the plane y = 0, albedo `ks`, exponent `n`,
/// no diffuse part) with a field of view so narrow that every pixel sees the origin; `before` and `after` are TOML
/// put before the tables (a background) and after them (a light).
fn glossy_floor(eye: DVec3, ks: f64, n: f64, before: &str, after: &str) -> Scene {
    scene(&format!(
        r#"
        {before}
        [camera]
        eye = [{}, {}, {}]
        look_at = [0, 0, 0]
        up = [0, 0, 1]
        fov_y = 0.01
        [image]
        width = 48
        height = 48
        spp = 16
        [materials.gloss]
        type = "glossy"
        kd = 0
        ks = {ks}
        ns = {n}
        [[quad]]
        origin = [-50, 0, -50]
        u = [0, 0, 100]
        v = [100, 0, 0]
        material = "gloss"
        {after}
        "#,
        eye.x, eye.y, eye.z
    ))
}

#[test]
fn glossy_lobe_reflects_its_albedo() {
    // The quadrature's own error is a few 1e-6, three orders below the render's standard error.
    assert!((phong_albedo(10.0, 0.0) - 1.0).abs() < 1e-5, "{}", phong_albedo(10.0, 0.0));
    let ks = 0.8;
    for (n, theta_deg) in [(1.0, 0.0), (10.0, 0.0), (256.0, 0.0), (10.0, 60.0), (256.0, 75.0), (1.0, 45.0)] {
        let theta = f64::to_radians(theta_deg);
        // A camera looking at the origin of a glossy floor from `theta`, in a uniform background of 1: the pixel is
        // the reflected background, ks times the lobe's albedo.
        let eye = DVec3::new(-theta.sin(), theta.cos(), 0.0) * 3.0;
        let s = glossy_floor(eye, ks, n, "background = 1", "");
        let want = ks * phong_albedo(n, theta);
        if theta_deg == 0.0 {
            assert!((want - ks).abs() < 1e-5, "normal incidence albedo {want}");
        }
        assert_mean(&render(&s), want, 0.0, 3e-3, &format!("glossy n = {n} at {theta_deg} degrees"));
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Glass: energy and Fresnel.

/// A glass sphere of radius 1 at the origin seen through its centre from +z, `extra` TOML added.
fn glass_scene(roughness: f64, background: f64, extra: &str) -> Scene {
    scene(&format!(
        r#"
        background = {background}
        [camera]
        eye = [0.0, 0.0, 4.0]
        look_at = [0.0, 0.0, 0.0]
        fov_y = 0.01
        [image]
        width = 48
        height = 48
        spp = 16
        [render]
        max_depth = 50
        [materials.glass]
        type = "dielectric"
        ior = 1.5
        roughness = {roughness}
        [[sphere]]
        center = [0, 0, 0]
        radius = 1
        subdivisions = 6
        material = "glass"
        {extra}
        "#
    ))
}

#[test]
fn glass_in_a_furnace_conserves_energy() {
    // In a uniform background of 1, every path through clear glass ends in the background: the pixel is 1 less
    // what ray-tree attenuation and max_depth cut (paths below 1e-3 throughput). The radiance scaling by the
    // relative index squared on the way in must be undone on the way out.
    let smooth = render(&glass_scene(0.0, 1.0, ""));
    let (m, _) = mean_and_error(&smooth, 0);
    assert!((0.995..=1.0 + 1e-5).contains(&m), "smooth glass furnace: {m}");
    for roughness in [0.05, 0.3] {
        let pixels = render(&glass_scene(roughness, 1.0, ""));
        for c in 0..3 {
            let (m, se) = mean_and_error(&pixels, c);
            // A rough dielectric loses what single scattering off microfacets does not return (a few percent at
            // most at these roughnesses, Walter et al. 2007) and never gains.
            assert!(m < 1.0 + Z_CRIT * se && m > 0.9, "roughness {roughness}: furnace {m} +- {se}");
        }
    }
}

#[test]
fn nearly_smooth_rough_glass_matches_fresnel() {
    // Through the centre of the sphere every bounce is at normal incidence, R = ((1.5 - 1) / (1.5 + 1))^2 = 0.04:
    // of the light the camera looks for, (1 - R)^2 / (1 - R^2) = (1 - R) / (1 + R) comes through the sphere and
    // R + (1 - R)^2 R / (1 - R^2) = 2R / (1 + R) is reflected, counting every inner bounce. An emitter behind the
    // sphere sees the first, one behind the camera (facing the sphere) the second. Smooth glass gets both exactly;
    // a rough dielectric of roughness 0.01 must agree statistically: the Fresnel weighting of its reflected and
    // refracted rays.
    let r = 0.04;
    let behind = "[[light]]\ntype = \"quad\"\norigin = [-20, -20, -3]\nu = [40, 0, 0]\nv = [0, 40, 0]\nradiance = 1\n";
    let front = "[[light]]\ntype = \"quad\"\norigin = [-20, -20, 5]\nu = [0, 40, 0]\nv = [40, 0, 0]\nradiance = 1\n";
    for (what, light, want) in
        [("transmission", behind, (1.0 - r) / (1.0 + r)), ("reflection", front, 2.0 * r / (1.0 + r))]
    {
        let (smooth, _) = mean_and_error(&render(&glass_scene(0.0, 0.0, light)), 0);
        // Ray-tree attenuation drops the paths below 1e-3, here (1 - R)^2 R^3 = 6e-5 and less.
        assert!((smooth - want).abs() < 1e-4, "smooth {what}: {smooth}, exact {want}");
        // The same cut paths, 1e-4 at most, are its known bias; a wrong Fresnel weight is off by percents.
        let rough = render(&glass_scene(0.01, 0.0, light));
        assert_mean(&rough, want, 1e-4, 3e-3, &format!("roughness 0.01, {what}"));
    }
}

#[test]
fn glossy_lobe_points_along_the_mirror_direction() {
    // The same floor under an emitter of radiance 1 covering the quarter-space x > 0, y > 0 (a huge quad at y = 1
    // from x = 0), black elsewhere: the pixel is ks times the lobe's albedo over x > 0. A lobe around the mirror
    // direction at 60 degrees puts most of its mass there, one around the normal exactly half, one around the
    // wrong mirror direction little; at normal incidence it is half whatever the exponent.
    let ks = 0.8;
    for (n, theta_deg) in [(10.0, 0.0), (10.0, 30.0), (256.0, 3.0), (64.0, 60.0)] {
        let theta = f64::to_radians(theta_deg);
        // Below the emitter, on the side it does not cover.
        let eye = DVec3::new(-theta.sin(), theta.cos(), 0.0) * 0.3;
        let light =
            "[[light]]\ntype = \"quad\"\norigin = [0, 1, -1000]\nu = [1000, 0, 0]\nv = [0, 0, 2000]\nradiance = 1";
        let s = glossy_floor(eye, ks, n, "", light);
        let want = ks * phong_albedo_within(n, theta, |w| w.x > 0.0);
        if theta_deg == 0.0 {
            assert!((want - ks / 2.0).abs() < 1e-5, "normal incidence half albedo {want}");
        }
        assert_mean(&render(&s), want, 0.0, 3e-3, &format!("glossy n = {n} at {theta_deg} degrees, x > 0"));
    }
}
