//! A user-defined assembly policy: sort each batch of secondary rays by direction octant, then cut packets that
//! never mix octants. Every packet's rays then share their direction signs, which is what the packet kernel's
//! interval-arithmetic culling test needs to apply.
//!
//! Run with `cargo run --release --example octant_policy`. It renders the default scene with this policy and with
//! the built-in ray-type policy, checks that the images are identical, and prints the packet occupancy of each.
//! `cargo test` runs the same check (`[[example]] test = true` in Cargo.toml) on a smaller image.

use bumpalo::collections::Vec as BVec;
use raystream::policy::{AssemblyPolicy, Policy};
use raystream::render::{RenderOptions, RenderOutput, Renderer};
use raystream::stream::{Packet, RayStream, RayType};

/// Groups rays by the signs of their direction components.
struct OctantPolicy;

fn octant(rays: &RayStream<'_>, i: usize) -> u8 {
    u8::from(rays.direction(i).x.is_sign_negative())
        | u8::from(rays.direction(i).y.is_sign_negative()) << 1
        | u8::from(rays.direction(i).z.is_sign_negative()) << 2
}

impl AssemblyPolicy for OctantPolicy {
    fn name(&self) -> &str {
        "octant"
    }

    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>) {
        // A stable counting sort by octant keeps spawn order, and with it coherence, inside each octant.
        let n = rays.len();
        let mut starts = [0usize; 9];
        for i in 0..n {
            starts[octant(rays, i) as usize + 1] += 1;
        }
        for k in 1..9 {
            starts[k] += starts[k - 1];
        }
        let group_ends: [usize; 8] = std::array::from_fn(|k| starts[k + 1]);
        let mut sorted = RayStream::with_capacity_in(n, rays.arena());
        let mut slots: Vec<(usize, usize)> = (0..n).map(|i| (0, i)).collect();
        for (i, slot) in slots.iter_mut().enumerate() {
            let k = octant(rays, i) as usize;
            *slot = (starts[k], i);
            starts[k] += 1;
        }
        slots.sort_unstable();
        for &(_, i) in &slots {
            sorted.push(rays.get(i));
        }
        for i in 0..n {
            rays.set(i, sorted.get(i));
        }
        let mut group_start = 0;
        for end in group_ends {
            for start in (group_start..end).step_by(max_packet.max(1)) {
                packets.push(Packet { start: start as u32, len: (end - start).min(max_packet) as u32 });
            }
            group_start = end;
        }
    }
}

/// Renders the default scene at `width` x `height` with [`OctantPolicy`] and with the ray-type policy, and checks
/// that the images are identical: a policy changes grouping, never the image.
fn render_both(width: u32, height: u32) -> anyhow::Result<[RenderOutput; 2]> {
    let mut scene = raystream::scene::default_scene();
    scene.image.width = width;
    scene.image.height = height;
    let renderer = Renderer::new(&scene)?;
    let options = RenderOptions::default();
    let ours = renderer.render(&OctantPolicy, &options)?;
    let reference = renderer.render(&Policy::RayType, &options)?;
    anyhow::ensure!(ours.image == reference.image, "the octant policy changed the image");
    Ok([ours, reference])
}

fn main() -> anyhow::Result<()> {
    let [ours, reference] = render_both(320, 240)?;
    for (name, out) in [(OctantPolicy.name(), &ours), (Policy::RayType.name(), &reference)] {
        let by_type = out.stats.by_type();
        let occupancy: Vec<String> = [RayType::Shadow, RayType::Reflection, RayType::Refraction]
            .iter()
            .map(|&k| format!("{} {:.1}", k.name(), by_type[k.index()].rays_per_packet()))
            .collect();
        println!("{name:>8}: {:.3} s, rays per packet: {}", out.elapsed.as_secs_f64(), occupancy.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octant_policy_renders_the_ray_type_image() {
        let [ours, reference] = render_both(160, 120).unwrap();
        // The same rays were traced, only grouped differently.
        assert_eq!(ours.stats.total_rays(), reference.stats.total_rays());
    }
}
