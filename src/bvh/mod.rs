//! TEMPORARY brute-force stand-in with the BVH's interface, replaced on merge of the bvh branch.
use crate::ray::{Hit, PacketRays, Ray};
use glam::Vec3;

/// Stand-in.
pub struct Bvh {
    tris: Vec<[Vec3; 3]>,
}

fn hit_tri(r: &Ray, t: &[Vec3; 3]) -> Option<f32> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = r.direction.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let s = r.origin - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = r.direction.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let tt = e2.dot(q) * inv;
    (tt >= r.tnear && tt <= r.tfar).then_some(tt)
}

impl Bvh {
    /// Stand-in.
    pub fn build(tris: &[[Vec3; 3]]) -> Bvh {
        Bvh { tris: tris.to_vec() }
    }
    /// Stand-in.
    pub fn intersect(&self, r: &Ray) -> Hit {
        let mut best = Hit::NONE;
        for (i, t) in self.tris.iter().enumerate() {
            if let Some(tt) = hit_tri(r, t) {
                if tt < best.t {
                    best = Hit { t: tt, prim: i as u32 };
                }
            }
        }
        best
    }
    /// Stand-in.
    pub fn occluded(&self, r: &Ray) -> bool {
        self.tris.iter().any(|t| hit_tri(r, t).is_some())
    }
    /// Stand-in.
    pub fn intersect_packet(&self, rays: PacketRays, t: &mut [f32], prim: &mut [u32]) {
        for i in 0..rays.len() {
            let h = self.intersect(&rays.ray(i));
            t[i] = h.t;
            prim[i] = h.prim;
        }
    }
    /// Stand-in.
    pub fn occluded_packet(&self, rays: PacketRays, occ: &mut [bool]) {
        for i in 0..rays.len() {
            occ[i] = self.occluded(&rays.ray(i));
        }
    }
}
