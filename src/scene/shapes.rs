//! Built-in shapes, tessellated to triangles.
//!
//! Every shape comes back as a [`Geometry`] whose `material_of` holds *local* material slots (0, or 0 and 1 for a
//! checkerboard) for the scene loader to map to scene materials. Faces are wound counter-clockwise seen from
//! outside (for the checkerboard and the quad: seen from the side their normal points to), and vertices are shared
//! between neighbouring triangles, so closed shapes are watertight.

use std::collections::HashMap;

use glam::Vec3;

use super::Geometry;

/// Deepest icosphere subdivision accepted: level `n` has `20 * 4^n` triangles (327,680 at 7).
pub const MAX_SPHERE_LEVEL: u32 = 7;
/// Most checkerboard tiles per side accepted.
pub const MAX_CHECKER_TILES: u32 = 1024;

/// An icosphere: the icosahedron subdivided `level` times (clamped to [`MAX_SPHERE_LEVEL`]) and projected onto the
/// sphere. Its vertices lie exactly on the sphere, so its faces lie slightly inside it. Each vertex carries the
/// sphere's exact normal there as its shading normal, so shading sees a smooth sphere; [`Geometry::flatten`]
/// drops them for a faceted one.
pub fn icosphere(center: Vec3, radius: f32, level: u32) -> Geometry {
    let (mut unit, mut faces) = icosahedron();
    let mut midpoints = HashMap::new();
    for _ in 0..level.min(MAX_SPHERE_LEVEL) {
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = midpoint(&mut unit, &mut midpoints, a, b);
            let bc = midpoint(&mut unit, &mut midpoints, b, c);
            let ca = midpoint(&mut unit, &mut midpoints, c, a);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    let positions = unit.iter().map(|&p| center + radius * p).collect();
    let normal_indices = faces.clone();
    Geometry { normals: unit, normal_indices, ..single_material(positions, faces) }
}

fn icosahedron() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let raw = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let vertices = raw.iter().map(|&p| Vec3::from_array(p).normalize()).collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    (vertices, faces)
}

/// The vertex halfway along edge `a`-`b`, projected to the unit sphere; shared by both faces of the edge.
fn midpoint(vertices: &mut Vec<Vec3>, cache: &mut HashMap<(u32, u32), u32>, a: u32, b: u32) -> u32 {
    let key = (a.min(b), a.max(b));
    *cache.entry(key).or_insert_with(|| {
        vertices.push((vertices[a as usize] + vertices[b as usize]).normalize());
        (vertices.len() - 1) as u32
    })
}

/// A square floor in the plane `y = center.y`, `size` on a side, of `tiles x tiles` squares (clamped to
/// 1..=[`MAX_CHECKER_TILES`]) alternating between slot 0 and slot 1; the tile at the -x, -z corner is slot 0.
/// Faces point up (+y). Tiles are two triangles each, row by row from -z, each row from -x.
pub fn checkerboard(center: Vec3, size: f32, tiles: u32) -> Geometry {
    let n = tiles.clamp(1, MAX_CHECKER_TILES);
    let step = size / n as f32;
    let origin = center - Vec3::new(size / 2.0, 0.0, size / 2.0);
    let mut g = Geometry::default();
    for j in 0..=n {
        for i in 0..=n {
            g.positions.push(origin + Vec3::new(i as f32 * step, 0.0, j as f32 * step));
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            g.indices.extend([[a, c, b], [a, d, c]]);
            g.material_of.extend([(i + j) % 2; 2]);
        }
    }
    g
}

/// An axis-aligned box centred on `center` with edge lengths `size`: 8 shared vertices, 12 triangles.
pub fn cuboid(center: Vec3, size: Vec3) -> Geometry {
    let positions: Vec<Vec3> = (0..8u32)
        .map(|k| {
            let sign = Vec3::new((k & 1) as f32, ((k >> 1) & 1) as f32, ((k >> 2) & 1) as f32) * 2.0 - 1.0;
            center + sign * size / 2.0
        })
        .collect();
    let quads = [[0, 2, 6, 4], [1, 3, 7, 5], [0, 1, 5, 4], [2, 3, 7, 6], [0, 1, 3, 2], [4, 5, 7, 6]];
    let mut faces = Vec::new();
    for q in quads {
        let p = |k: usize| positions[q[k] as usize];
        let normal = (p(1) - p(0)).cross(p(2) - p(0));
        let outward = (p(0) + p(2)) / 2.0 - center;
        // The cyclic corner order fixes the winding only up to a flip; choose the one facing out.
        let q = if normal.dot(outward) >= 0.0 { q } else { [q[0], q[3], q[2], q[1]] };
        faces.extend([[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
    }
    single_material(positions, faces)
}

/// The parallelogram with corners `origin`, `origin + u`, `origin + u + v`, `origin + v`, as two triangles facing
/// `u x v`.
pub fn quad(origin: Vec3, u: Vec3, v: Vec3) -> Geometry {
    single_material(vec![origin, origin + u, origin + u + v, origin + v], vec![[0, 1, 2], [0, 2, 3]])
}

fn single_material(positions: Vec<Vec3>, indices: Vec<[u32; 3]>) -> Geometry {
    let material_of = vec![0; indices.len()];
    Geometry { positions, indices, material_of, ..Geometry::default() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every edge of a closed, consistently wound mesh appears once in each direction.
    fn assert_watertight(g: &Geometry) {
        let mut edges = HashMap::new();
        for t in &g.indices {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(a, b), &count) in &edges {
            assert_eq!(count, 1, "edge {a}-{b} repeated");
            assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} has no twin");
        }
    }

    fn assert_outward(g: &Geometry, center: Vec3) {
        for i in 0..g.len() {
            let [a, b, c] = g.triangle(i);
            assert!((b - a).cross(c - a).dot((a + b + c) / 3.0 - center) > 0.0, "triangle {i} faces in");
        }
    }

    #[test]
    fn icosphere_is_closed_and_outward() {
        for level in 0..4 {
            let g = icosphere(Vec3::new(1.0, 2.0, 3.0), 2.0, level);
            assert_eq!(g.len(), 20 * 4usize.pow(level));
            assert_eq!(g.positions.len(), 10 * 4usize.pow(level) + 2);
            assert_watertight(&g);
            assert_outward(&g, Vec3::new(1.0, 2.0, 3.0));
            assert!(g.positions.iter().all(|p| ((*p - Vec3::new(1.0, 2.0, 3.0)).length() - 2.0).abs() < 1e-5));
            // The shading normals are the sphere's: radial at every corner, and unit length.
            for i in 0..g.len() {
                let normals = g.shading_normals(i).expect("every icosphere triangle is smooth");
                for (p, n) in g.triangle(i).iter().zip(normals) {
                    assert!((n.length() - 1.0).abs() < 1e-6);
                    assert!(((*p - Vec3::new(1.0, 2.0, 3.0)) / 2.0 - n).length() < 1e-5, "{p} has normal {n}");
                }
            }
        }
    }

    #[test]
    fn cuboid_is_closed_and_outward() {
        let g = cuboid(Vec3::ONE, Vec3::new(1.0, 2.0, 3.0));
        assert_watertight(&g);
        assert_outward(&g, Vec3::ONE);
        assert_eq!(g.bounds(), Some((Vec3::new(0.5, 0.0, -0.5), Vec3::new(1.5, 2.0, 2.5))));
    }

    #[test]
    fn checkerboard_alternates_and_faces_up() {
        let g = checkerboard(Vec3::ZERO, 4.0, 4);
        assert_eq!(g.len(), 32);
        assert_eq!(&g.material_of[..8], &[0, 0, 1, 1, 0, 0, 1, 1]);
        assert_eq!(&g.material_of[8..10], &[1, 1]);
        for i in 0..g.len() {
            let [a, b, c] = g.triangle(i);
            assert!((b - a).cross(c - a).y > 0.0);
        }
        assert_eq!(g.bounds(), Some((Vec3::new(-2.0, 0.0, -2.0), Vec3::new(2.0, 0.0, 2.0))));
    }

    #[test]
    fn quad_faces_u_cross_v() {
        let g = quad(Vec3::ZERO, Vec3::X, Vec3::Y);
        for i in 0..2 {
            let [a, b, c] = g.triangle(i);
            assert!((b - a).cross(c - a).z > 0.0);
        }
    }
}
