//! raystream against Embree on identical rays: runs only when `RAYSTREAM_EMBREE_RAYS` names a dump directory made
//! by `../shared/anchors/embree-rays` on the conference room (see `../shared/README.md`).

use raystream::bvh::Bvh;
use raystream::ray::Hit;
use raystream::trace::{self, Kernel};
use std::path::{Path, PathBuf};

fn load_obj(path: &Path) -> Vec<[glam::Vec3; 3]> {
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let (models, _) = tobj::load_obj(path, &opts).expect("loading the OBJ");
    let mut tris = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let v = |i: u32| glam::Vec3::new(p[3 * i as usize], p[3 * i as usize + 1], p[3 * i as usize + 2]);
        tris.extend(m.mesh.indices.chunks_exact(3).map(|f| [v(f[0]), v(f[1]), v(f[2])]));
    }
    tris
}

/// Embree's hits: f32 t then u32 triangle per ray.
fn read_hits(path: &Path) -> Vec<Hit> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    b.chunks_exact(8)
        .map(|c| Hit {
            t: f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            prim: u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
        })
        .collect()
}

/// compare_hits.py's rule: hit or miss agree, and on a hit t within 1e-4 relative (absolute below 1).
fn agree(a: &Hit, b: &Hit) -> bool {
    let (ha, hb) = (a.t.is_finite(), b.t.is_finite());
    ha == hb && (!ha || (a.t - b.t).abs() <= 1e-4 * b.t.abs().max(1.0))
}

#[test]
fn conference_agrees_with_embree() {
    let Some(dir) = std::env::var_os("RAYSTREAM_EMBREE_RAYS").map(PathBuf::from) else {
        eprintln!("skipping: RAYSTREAM_EMBREE_RAYS not set (a dump directory of ../shared/anchors/embree-rays)");
        return;
    };
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes/conference/conference.obj");
    if !scene.exists() {
        eprintln!("skipping: {} not present", scene.display());
        return;
    }
    let bvh = Bvh::build(&load_obj(&scene));
    for set in ["primary", "reflection", "diffuse"] {
        let rays = trace::read_rays(dir.join(format!("{set}.rays"))).unwrap();
        let want = read_hits(&dir.join(format!("{set}.embree.hits")));
        assert_eq!(rays.len(), want.len(), "{set}");
        for kernel in [Kernel::Single, Kernel::Packet] {
            let got = trace::trace_closest(&bvh, &rays, kernel, trace::DEFAULT_PACKET, 0).unwrap();
            let n = got.iter().zip(&want).filter(|(g, w)| agree(g, w)).count();
            let share = n as f64 / rays.len() as f64;
            eprintln!("{set} {kernel:?}: {share:.6} agree with Embree");
            assert!(share >= 0.9999, "{set} {kernel:?}: only {share:.6} agree with Embree");
        }
    }
    let rays = trace::read_rays(dir.join("shadow.rays")).unwrap();
    let want = std::fs::read(dir.join("shadow.embree.occluded")).unwrap();
    assert_eq!(rays.len(), want.len());
    for kernel in [Kernel::Single, Kernel::Packet] {
        let got = trace::trace_occluded(&bvh, &rays, kernel, trace::DEFAULT_PACKET, 0).unwrap();
        let n = got.iter().zip(&want).filter(|(g, w)| **g == (**w != 0)).count();
        let share = n as f64 / rays.len() as f64;
        eprintln!("shadow {kernel:?}: {share:.6} agree with Embree");
        assert!(share >= 0.9999, "shadow {kernel:?}: only {share:.6} agree with Embree");
    }
}
