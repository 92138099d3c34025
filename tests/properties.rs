//! Property tests: invariants of the ray/triangle tests, and the scene front end (TOML, OBJ, MTL) never panicking
//! on arbitrary input. Case counts are bounded so the file runs in seconds.

use glam::{DVec3, Vec3};
use proptest::prelude::*;
use raystream::bvh::{intersect_triangle, is_degenerate, TriangleTest};
use raystream::ray::Ray;
use raystream::scene::{load_scene, Scene};
use std::path::Path;

const TESTS: [TriangleTest; 2] = [TriangleTest::Watertight, TriangleTest::MollerTrumbore];

/// The segment `p -> q` against a triangle in double precision: the segment parameter and barycentrics of the
/// crossing with the triangle's plane, or `None` when the segment is (nearly) parallel to the plane.
fn exact(tri: &[Vec3; 3], p: Vec3, q: Vec3) -> Option<(f64, [f64; 3])> {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (p, d) = (p.as_dvec3(), (q - p).as_dvec3());
    let n = (b - a).cross(c - a);
    let denom = n.dot(d);
    if denom.abs() < 1e-9 * n.length() * d.length() {
        return None;
    }
    let t = n.dot(a - p) / denom;
    let x = p + t * d;
    let area = |u: DVec3, v: DVec3, w: DVec3| (v - u).cross(w - u).dot(n) / n.length_squared();
    Some((t, [area(x, b, c), area(a, x, c), area(a, b, x)]))
}

/// Classifies a segment/triangle pair as surely a hit (`Some(true)`), surely a miss (`Some(false)`) or too close
/// to an edge or an end to say (`None`): single-precision tests may go either way within rounding of a boundary.
fn clear_answer(tri: &[Vec3; 3], p: Vec3, q: Vec3) -> Option<bool> {
    let (t, bary) = exact(tri, p, q)?;
    let margin = 1e-3;
    let min_b = bary.iter().cloned().fold(f64::INFINITY, f64::min);
    if min_b > margin && t > margin && t < 1.0 - margin {
        Some(true)
    } else if min_b < -margin || t < -margin || t > 1.0 + margin {
        Some(false)
    } else {
        None
    }
}

fn segment(p: Vec3, q: Vec3) -> Ray {
    Ray { origin: p, direction: q - p, tnear: 0.0, tfar: 1.0 }
}

fn point(r: f32) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn triangle() -> impl Strategy<Value = [Vec3; 3]> {
    (point(2.0), point(2.0), point(2.0))
        .prop_map(|(a, b, c)| [a, b, c])
        .prop_filter("non-degenerate", |t| !is_degenerate(t) && (t[1] - t[0]).cross(t[2] - t[0]).length() > 1e-3)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// A segment from p to q hits the triangle iff q to p does, at the same point within tolerance.
    #[test]
    fn reversal_symmetry(tri in triangle(), p in point(4.0), q in point(4.0)) {
        for test in TESTS {
            let fwd = intersect_triangle(&segment(p, q), &tri, test);
            let back = intersect_triangle(&segment(q, p), &tri, test);
            if let Some(expect) = clear_answer(&tri, p, q) {
                prop_assert_eq!(fwd.is_some(), expect, "{:?} forward", test);
                prop_assert_eq!(back.is_some(), expect, "{:?} backward", test);
            }
            if let (Some(tf), Some(tb)) = (fwd, back) {
                let (xf, xb) = (p + tf * (q - p), q + tb * (p - q));
                prop_assert!((xf - xb).length() < 1e-4, "{:?}: {} vs {}", test, xf, xb);
            }
        }
    }

    /// Moving the triangle and the segment by the same offset changes neither the answer nor (beyond the rounding
    /// of the larger coordinates) the hit distance.
    #[test]
    fn translation_invariance(tri in triangle(), p in point(4.0), q in point(4.0), off in point(100.0)) {
        let moved = tri.map(|v| v + off);
        for test in TESTS {
            let here = intersect_triangle(&segment(p, q), &tri, test);
            let there = intersect_triangle(&segment(p + off, q + off), &moved, test);
            if clear_answer(&tri, p, q).is_some() && clear_answer(&moved, p + off, q + off).is_some() {
                prop_assert_eq!(here.is_some(), there.is_some(), "{:?}", test);
            }
            if let (Some(a), Some(b)) = (here, there) {
                // Coordinates near 100 carry about 1e-5 of rounding each; compare the hit positions, moved back.
                let (xa, xb) = (p + a * (q - p), p + off + b * (q - p));
                prop_assert!((xa - (xb - off)).length() < 1e-3, "{:?}: {} vs {}", test, xa, xb - off);
            }
        }
    }

    /// A reported hit lies on the triangle: its barycentrics are within tolerance of `[0, 1]` and it is on the
    /// plane, and its distance is inside the segment.
    #[test]
    fn hit_point_lies_on_the_triangle(tri in triangle(), p in point(4.0), q in point(4.0)) {
        for test in TESTS {
            if let Some(t) = intersect_triangle(&segment(p, q), &tri, test) {
                prop_assert!((0.0..=1.0).contains(&t), "{:?}: t {}", test, t);
                if let Some((te, bary)) = exact(&tri, p, q) {
                    let len = (q - p).length() as f64;
                    prop_assert!((te - t as f64).abs() * len < 1e-4, "{:?}: t {} exact {}", test, t, te);
                    for b in bary {
                        prop_assert!((-1e-4..=1.0 + 1e-4).contains(&b), "{:?}: barycentric {}", test, b);
                    }
                }
            }
        }
    }
}

// ---- the front end never panics ----------------------------------------------------------------------------------

const TOML_TOKENS: &[&str] = &[
    "\n",
    "\n",
    " ",
    "=",
    "[",
    "]",
    "[[",
    "]]",
    ",",
    "\"",
    "{",
    "}",
    "#",
    ".",
    "-",
    "0",
    "1",
    "1e9",
    "-1e-40",
    "nan",
    "inf",
    "-inf",
    "1e400",
    "0x10",
    "true",
    "4294967296",
    "\"diffuse\"",
    "\"mirror\"",
    "\"dielectric\"",
    "\"glass\"",
    "camera",
    "eye",
    "look_at",
    "up",
    "fov_y",
    "image",
    "width",
    "height",
    "spp",
    "render",
    "max_depth",
    "cutoff",
    "light",
    "position",
    "intensity",
    "materials",
    "materials.a",
    "type",
    "kd",
    "ks",
    "ns",
    "kr",
    "ior",
    "tint",
    "sphere",
    "center",
    "radius",
    "subdivisions",
    "checkerboard",
    "size",
    "tiles",
    "cuboid",
    "quad",
    "mesh",
    "path",
    "\"missing.obj\"",
    "material",
    "\"a\"",
    "background",
    "root",
    "[0,0,0]",
    "[1,2,3]",
    "[nan,0,0]",
    "[1e39,0,0]",
    "translate",
    "scale",
    "rotate",
    "transform",
    "é",
    "\u{0}",
];

const OBJ_TOKENS: &[&str] = &[
    "\n",
    "\n",
    " ",
    "v",
    "vn",
    "vt",
    "f",
    "o",
    "g",
    "s",
    "usemtl",
    "mtllib",
    "m.mtl",
    "x.mtl",
    "/",
    "//",
    "0",
    "1",
    "2",
    "3",
    "-1",
    "-4",
    "99999999999",
    "1.5",
    "nan",
    "inf",
    "-0",
    "1e39",
    "#",
    "\\",
    "newmtl",
    "Kd",
    "Ks",
    "Ns",
    "Ni",
    "d",
    "Tr",
    "illum",
    "Ke",
    "map_Kd",
    "red",
    "é",
    "\r",
    "\t",
];

fn tokens(vocab: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop::collection::vec(prop::sample::select(vocab), 0..80).prop_map(|v| v.concat())
}

fn scratch_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("raystream-props-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Token soup and arbitrary text into the TOML front end: a scene or an error, never a panic.
    #[test]
    fn toml_front_end_never_panics(text in tokens(TOML_TOKENS), junk in ".{0,64}") {
        let _ = Scene::from_toml_str(&text, Path::new("fuzz.toml"));
        let _ = Scene::from_toml_str(&junk, Path::new("fuzz.toml"));
        let _ = Scene::from_toml_str(&format!("{text}{junk}"), Path::new("fuzz.toml"));
    }

    /// Token soup and arbitrary bytes as an OBJ with an MTL beside it, loaded through the scene loader.
    #[test]
    fn obj_and_mtl_front_end_never_panics(
        obj in tokens(OBJ_TOKENS),
        mtl in tokens(OBJ_TOKENS),
        bytes in prop::collection::vec(any::<u8>(), 0..128),
    ) {
        let dir = scratch_dir();
        let (o, m) = (dir.join("f.obj"), dir.join("m.mtl"));
        std::fs::write(&m, mtl.as_bytes()).unwrap();
        std::fs::write(&o, format!("mtllib m.mtl\n{obj}")).unwrap();
        let _ = load_scene(&o);
        std::fs::write(&o, &bytes).unwrap();
        let _ = load_scene(&o);
        // A TOML scene naming the OBJ, so mesh loading from a scene file is covered too.
        let _ = Scene::from_toml_str("[[mesh]]\npath = \"f.obj\"\n", &dir.join("s.toml"));
    }
}
