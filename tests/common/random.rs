//! Deterministic random scenes and rays for the kernel tests, drawn from the library's test-data generator
//! [`Pcg32`] (no rand crate): triangle soups, axis-aligned grids, random and camera rays, and an OBJ loader in face
//! order.
//!
//! Included by path (`#[path = "common/random.rs"] mod random;`) by the test files that need it.
#![allow(dead_code)] // each test binary uses its own subset of these helpers

use glam::Vec3;
use raystream::ray::Ray;
pub use raystream::rng::Pcg32;
use std::path::Path;

/// Triangles scattered in [-1, 1]^3, sizes from slivers to large, a share of them degenerate when asked.
pub fn soup(rng: &mut Pcg32, n: usize, degenerate: bool) -> Vec<[Vec3; 3]> {
    (0..n)
        .map(|i| {
            let c = rng.vec3(-1.0, 1.0);
            let size = 0.02 * 10f32.powf(rng.range(-1.0, 1.5));
            let mut t = [c + rng.direction() * size, c + rng.direction() * size, c + rng.direction() * size];
            if degenerate && i % 7 == 3 {
                match rng.below(4) {
                    0 => t[2] = t[0],
                    1 => t[2] = t[0] + (t[1] - t[0]) * 0.5,
                    2 => t[1].x = f32::NAN,
                    _ => t[0].y = f32::INFINITY,
                }
            }
            t
        })
        .collect()
}

/// Axis-aligned quads on a grid: faces lying exactly in slab planes, shared edges, exact float coordinates.
pub fn grid_boxes() -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            let (x, z) = (i as f32 * 0.5 - 1.0, j as f32 * 0.5 - 1.0);
            let (a, b, c, d) = (
                Vec3::new(x, 0.0, z),
                Vec3::new(x + 0.5, 0.0, z),
                Vec3::new(x + 0.5, 0.0, z + 0.5),
                Vec3::new(x, 0.0, z + 0.5),
            );
            tris.push([a, b, c]);
            tris.push([a, c, d]);
            // Walls standing on the floor: planes x = const.
            let up = Vec3::new(0.0, 0.5, 0.0);
            tris.push([a, d, d + up]);
            tris.push([a, d + up, a + up]);
        }
    }
    tris
}

/// Coordinates on and between [`grid_boxes`]'s grid lines (its lines are at multiples of 0.5 in [-1, 1]).
pub const GRID_COORDS: [f32; 7] = [-1.0, -0.75, -0.5, 0.0, 0.25, 0.5, 1.0];

/// Rays for [`grid_boxes`]: origins on its grid lines and planes (slab distances `0 * inf` = NaN), axis-parallel
/// and diagonal directions with signed zeros, unbounded and bounded (`tfar` 10, from 3 units off the grid).
pub fn grid_rays() -> Vec<Ray> {
    let mut rays = Vec::new();
    for &a in &GRID_COORDS {
        for &b in &GRID_COORDS {
            for &h in &[0.0f32, 0.25, 0.5, 1.0] {
                for d in [
                    Vec3::new(0.0, -1.0, 0.0),
                    Vec3::new(-0.0, -1.0, 0.0),
                    Vec3::new(0.0, -1.0, -0.0),
                    Vec3::new(1.0, 0.0, 0.0),
                    Vec3::new(-1.0, -0.0, 0.0),
                    Vec3::new(1.0, -0.0, -0.0),
                    Vec3::new(0.0, 0.0, 1.0),
                    Vec3::new(-0.0, 0.0, -1.0),
                    Vec3::new(1.0, -1.0, 0.0),
                    Vec3::new(-0.0, -1.0, 1.0),
                ] {
                    rays.push(Ray { origin: Vec3::new(a, h, b), direction: d, tnear: 0.0, tfar: f32::INFINITY });
                    rays.push(Ray { origin: Vec3::new(a - 3.0, h, b), direction: d, tnear: 0.0, tfar: 10.0 });
                }
            }
        }
    }
    rays
}

/// Rays from inside a box of half-size `scale` in any direction, and from outside aimed into it, with a mix of
/// intervals (tnear 0 or above, tfar finite, infinite or `f32::MAX`).
pub fn random_rays(rng: &mut Pcg32, n: usize, scale: f32) -> Vec<Ray> {
    (0..n)
        .map(|i| {
            let (origin, direction) = if i % 2 == 0 {
                // From inside the soup's box, any direction.
                (rng.vec3(-scale, scale), rng.direction() * rng.range(0.5, 2.0))
            } else {
                // From outside, aimed at a point inside.
                let o = rng.direction() * 3.0 * scale;
                (o, rng.vec3(-scale, scale) - o)
            };
            let (tnear, tfar) = match i % 5 {
                0 => (0.0, f32::INFINITY),
                1 => (0.1, f32::INFINITY),
                2 => (0.0, 0.8),
                3 => (1e-4, 2.0),
                _ => (0.0, f32::MAX),
            };
            Ray { origin, direction, tnear, tfar }
        })
        .collect()
}

/// Rays from one eye through a grid on an image plane: what a 16x16 tile of a camera makes.
pub fn camera_rays(rng: &mut Pcg32, n: usize, eye: Vec3, mixed_signs: bool) -> Vec<Ray> {
    let side = (n as f32).sqrt().ceil() as usize;
    let centre = if mixed_signs { Vec3::ZERO } else { rng.vec3(-0.5, 0.5) };
    let fwd = (centre - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    // A wide field of view straddling the forward axis gives both signs on the image-plane axes.
    let fov = if mixed_signs { 1.5 } else { 0.05 };
    (0..n)
        .map(|i| {
            let (x, y) = ((i % side) as f32 / side as f32 - 0.5, (i / side) as f32 / side as f32 - 0.5);
            Ray { origin: eye, direction: fwd + right * x * fov + up * y * fov, tnear: 0.0, tfar: f32::INFINITY }
        })
        .collect()
}

/// Loads an OBJ's triangles in face order (fan triangulation).
pub fn load_obj(path: &Path) -> Vec<[Vec3; 3]> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj(path, &opts).expect("loading the OBJ");
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let v = |i: u32| Vec3::new(p[3 * i as usize], p[3 * i as usize + 1], p[3 * i as usize + 2]);
        for f in m.mesh.indices.chunks_exact(3) {
            tris.push([v(f[0]), v(f[1]), v(f[2])]);
        }
    }
    tris
}
