//! Assembly policies: how a batch of secondary rays is cut into the packets that traverse together.
//!
//! The paper compares two ways of grouping each bounce's rays: by ray type (all reflection rays of a bounce form
//! one stream, all shadow rays another, ...) and in runs by material (Manta: the rays spawned by one run of
//! consecutive same-material hits stay together). Its baseline traces camera rays in packets and everything else
//! alone. Here each is a named type implementing [`AssemblyPolicy`], and a caller can plug in its own.
//!
//! A policy only decides grouping. Every ray's answer is the same whichever packet it travels in, so every policy
//! gives the same image, bit for bit; what changes is speed and the packet statistics.

use bumpalo::collections::Vec as BVec;

use crate::error::{Error, Result};
use crate::stream::{Packet, RayStream};

/// Cuts batches of secondary rays into packets.
///
/// The render loop calls [`AssemblyPolicy::assemble`] once per batch taken from a queue. A batch holds rays of
/// one type and one depth, in the order they were spawned. Camera rays are not assembled: the generate stage lays
/// them out in pixel blocks already.
pub trait AssemblyPolicy: Sync {
    /// A short name for reports.
    fn name(&self) -> &str;

    /// Cuts `rays` into packets of at most `max_packet` rays, pushed onto `packets` (empty on entry) in any order.
    /// Every ray must fall in exactly one packet. The policy may reorder `rays` first (for instance to sort them),
    /// but must not change them. The render loop checks the packets ([`assemble_checked`]) and stops with an
    /// error when they break this.
    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>);

    /// The most rays this policy puts in a packet of secondary rays when allowed `max_packet`: what the render's
    /// `auto` kernel is chosen by ([`crate::render::RenderOptions::workload`]). A policy that traces every
    /// secondary ray alone says 1, so that its rays get the single-ray kernel.
    fn packet_limit(&self, max_packet: usize) -> usize {
        max_packet
    }
}

/// Runs `policy` on a batch and checks that it kept the [`AssemblyPolicy`] contract: every ray of `rays` in
/// exactly one packet, no packet empty or longer than `max_packet`, the batch's length unchanged. `seen` is
/// scratch (one flag per ray, in the caller's arena). The render loop calls this for every batch, so a broken
/// policy stops the render with an error instead of silently dropping or doubling rays' light.
///
/// # Errors
/// [`Error::Setting`] naming the policy and the first breach found.
pub fn assemble_checked<P: AssemblyPolicy + ?Sized>(
    policy: &P,
    rays: &mut RayStream<'_>,
    max_packet: usize,
    packets: &mut BVec<'_, Packet>,
    seen: &mut BVec<'_, bool>,
) -> Result<()> {
    let n = rays.len();
    packets.clear();
    policy.assemble(rays, max_packet, packets);
    check_packets(n, rays.len(), max_packet, packets, seen)
        .map_err(|breach| Error::Setting(format!("assembly policy '{}' broke its contract: {breach}", policy.name())))
}

/// The first breach of the assembly contract, if any (see [`assemble_checked`]).
fn check_packets(
    before: usize,
    n: usize,
    max_packet: usize,
    packets: &[Packet],
    seen: &mut BVec<'_, bool>,
) -> std::result::Result<(), String> {
    if n != before {
        return Err(format!("the batch had {before} rays and has {n} after assembly (rays may move, not come or go)"));
    }
    seen.clear();
    seen.resize(n, false);
    let mut covered = 0;
    for (k, p) in packets.iter().enumerate() {
        let (start, len) = (p.start as usize, p.len as usize);
        if len == 0 || len > max_packet.max(1) {
            return Err(format!("packet {k} holds {len} rays, outside 1..={}", max_packet.max(1)));
        }
        let Some(end) = start.checked_add(len).filter(|&e| e <= n) else {
            let end = u64::from(p.start) + u64::from(p.len);
            return Err(format!("packet {k} (rays {start}..{end}) runs past the batch of {n} rays"));
        };
        for i in start..end {
            if std::mem::replace(&mut seen[i], true) {
                return Err(format!("ray {i} of {n} is in two packets (the second is packet {k})"));
            }
        }
        covered += len;
    }
    if covered != n {
        // Every ray marked was marked once, so some are unmarked: name the first.
        let i = seen.iter().position(|&s| !s).unwrap_or(0);
        return Err(format!("ray {i} of {n} is in no packet ({} of {n} rays left out)", n - covered));
    }
    Ok(())
}

/// Cuts a batch into consecutive packets of `max_packet` rays; the last may be shorter.
pub fn chunks(len: usize, max_packet: usize, packets: &mut BVec<'_, Packet>) {
    let step = max_packet.max(1);
    for start in (0..len).step_by(step) {
        packets.push(Packet { start: start as u32, len: step.min(len - start) as u32 });
    }
}

/// Grouping by ray type, as in Boulos et al. 2007: the queue already holds one type of one bounce, so the batch is
/// simply cut into full packets in spawn order.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayTypePolicy;

impl AssemblyPolicy for RayTypePolicy {
    fn name(&self) -> &str {
        "ray-type"
    }

    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>) {
        chunks(rays.len(), max_packet, packets);
    }
}

/// Runs by material, as in Manta: a packet never spans two runs, where a run is the rays spawned by consecutive
/// hits of one parent packet that share a material (and, for shadow rays, one light).
#[derive(Clone, Copy, Debug, Default)]
pub struct RunsPolicy;

impl AssemblyPolicy for RunsPolicy {
    fn name(&self) -> &str {
        "runs"
    }

    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>) {
        let (mut start, run) = (0, rays.run());
        for i in 1..=rays.len() {
            if i == rays.len() || run[i] != run[start] || i - start == max_packet {
                packets.push(Packet { start: start as u32, len: (i - start) as u32 });
                start = i;
            }
        }
    }
}

/// The paper's baseline: camera rays in packets, every secondary ray traced alone.
#[derive(Clone, Copy, Debug, Default)]
pub struct SinglePolicy;

impl AssemblyPolicy for SinglePolicy {
    fn name(&self) -> &str {
        "single"
    }

    fn assemble(&self, rays: &mut RayStream<'_>, _max_packet: usize, packets: &mut BVec<'_, Packet>) {
        chunks(rays.len(), 1, packets);
    }

    fn packet_limit(&self, _max_packet: usize) -> usize {
        1
    }
}

/// The built-in policies, for choosing one at run time (the CLI's `--policy`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Policy {
    /// [`RayTypePolicy`].
    #[default]
    RayType,
    /// [`RunsPolicy`].
    Runs,
    /// [`SinglePolicy`].
    Single,
}

impl Policy {
    /// Every built-in policy.
    pub const ALL: [Policy; 3] = [Policy::RayType, Policy::Runs, Policy::Single];
}

impl AssemblyPolicy for Policy {
    fn name(&self) -> &str {
        match self {
            Policy::RayType => RayTypePolicy.name(),
            Policy::Runs => RunsPolicy.name(),
            Policy::Single => SinglePolicy.name(),
        }
    }

    fn assemble(&self, rays: &mut RayStream<'_>, max_packet: usize, packets: &mut BVec<'_, Packet>) {
        match self {
            Policy::RayType => RayTypePolicy.assemble(rays, max_packet, packets),
            Policy::Runs => RunsPolicy.assemble(rays, max_packet, packets),
            Policy::Single => SinglePolicy.assemble(rays, max_packet, packets),
        }
    }

    fn packet_limit(&self, max_packet: usize) -> usize {
        match self {
            Policy::RayType => RayTypePolicy.packet_limit(max_packet),
            Policy::Runs => RunsPolicy.packet_limit(max_packet),
            Policy::Single => SinglePolicy.packet_limit(max_packet),
        }
    }
}

impl std::str::FromStr for Policy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Policy::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown policy '{s}' (expected ray-type, runs or single)"))
    }
}
