//! Streams of rays: the renderer hands a whole stream to an [`Engine`], which traces it and returns
//! one result per ray, in the stream's order.
//!
//! How the packet engine packs a stream is its [`Packing`]:
//! - `Group`: consecutive rays in packets of eight, [`GROUP`] packets traversed together
//!   ([`traverse::intersect_group`]). For coherent streams: the primary rays of a tile (made in
//!   4×2 pixel blocks) and the shadow rays of a tile toward one light.
//! - `Sorted`: the stream sorted by a coherence key (direction octant, then a Morton code of the
//!   origin in the scene bounds), packed in eights, traced packet by packet and scattered back to
//!   the stream order: the gather–sort–repack step of ray-stream tracing (Áfra, Benthin, Wald and
//!   Munkberg, "Local Shading Coherence Extraction for SIMD-Efficient Path Tracing on CPUs", HPG
//!   2016).
//! - `Plain`: consecutive rays in packets of eight, each traced alone.

use super::packet::{Hit8, Ray8};
use super::{Hit, Ray, reference, scalar, traverse, wide};
use crate::compile::CompiledScene;
use crate::simd::{F8, Isa, LANES};

/// Which tracer runs a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Engine {
    /// One ray at a time: the oracle.
    Scalar,
    /// Eight-ray packets.
    Packet,
    /// One ray at a time in `f64` on `f64` geometry ([`reference`](mod@reference)): the measure of the `f32`
    /// engines' own error, 1.3–2.7× the time of [`Engine::Scalar`] (docs/accuracy.md). Needs a
    /// scene compiled with [`Settings::reference`](crate::compile::Settings::reference).
    Reference,
}

/// How the packet engine packs a stream (ignored by the scalar engine).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// Packets of eight consecutive rays, 64 packets traversed together.
    Group,
    /// The stream sorted by direction octant and origin, then packed in eights.
    Sorted,
    /// Packets of eight consecutive rays, each traversed alone.
    Plain,
    /// No packets: each ray alone through the 4-wide BVH; on scenes whose trace data the group
    /// traversals prefetch, eight rays walked in turn ([`wide::intersect_interleaved`]).
    Unpacked,
}

/// Packets per group: half a 32×32 tile's primary rays, and as many shadow or mirror rays as a
/// tile's stream holds up to 512 (`render::tile_size`). With the prefetches of the group traversal, 64 traced
/// copies-beast's and copies-ogre's shadow rays 5–14% faster than 32 in five alternated rounds,
/// and the rest within the noise (docs/performance-log.md, "Groups of 64 packets"); the masks of
/// [`super::traverse`] hold at most 64 ([`super::traverse::MAX_GROUP`]).
pub const GROUP: usize = 64;

/// A placeholder for unused slots of [`valid_rays`]' output.
const NO_RAY: Ray = Ray { origin: glam::Vec3::ZERO, dir: glam::Vec3::X, t_min: 0.0, t_max: 1.0 };

/// The valid rays of `chunk` (at most [`wide::INTERLEAVE`]) into `valid`, with their places in
/// `chunk` in `place`; returns how many.
fn valid_rays(
    chunk: &[Ray],
    valid: &mut [Ray; wide::INTERLEAVE],
    place: &mut [usize; wide::INTERLEAVE],
) -> usize {
    let mut n = 0;
    for (i, ray) in chunk.iter().enumerate().filter(|(_, r)| r.is_valid()) {
        (valid[n], place[n]) = (*ray, i);
        n += 1;
    }
    n
}

/// Per-thread buffers reused across streams.
#[derive(Default)]
struct Scratch {
    order: Vec<(u64, u32)>,
    packed: Vec<Ray>,
    packets: Vec<Ray8>,
    group_hits: Vec<Hit8>,
    group_blocked: Vec<u32>,
    /// The single-ray walks' stacks of the unpacked packing.
    walk_stack: Vec<(u32, u32, f32)>,
}

impl Scratch {
    /// The unpacked packing's walk stacks, at least `entries` long (grown, never cleared).
    fn walk_stack(&mut self, entries: usize) -> &mut [(u32, u32, f32)] {
        if self.walk_stack.len() < entries {
            self.walk_stack.resize(entries, (0, 0, 0.0));
        }
        &mut self.walk_stack
    }
}

/// Traces streams on one scene with one engine.
pub struct Tracer<'a> {
    pub scene: &'a CompiledScene,
    pub engine: Engine,
    /// The instruction set of the packet kernels ([`Isa::best`] unless set).
    pub isa: Isa,
    scratch: Scratch,
    bounds_min: [f32; 3],
    bounds_scale: [f32; 3],
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a CompiledScene, engine: Engine) -> Self {
        let root = &scene.nodes[0];
        let mut scale = [0.0; 3];
        #[allow(clippy::needless_range_loop)] // two arrays indexed by axis
        for a in 0..3 {
            let extent = root.max[a] - root.min[a];
            scale[a] = if extent > 0.0 && extent.is_finite() { 1023.0 / extent } else { 0.0 };
        }
        Tracer {
            scene,
            engine,
            isa: Isa::best(),
            scratch: Scratch::default(),
            bounds_min: root.min,
            bounds_scale: scale,
        }
    }

    /// Closest hits of `rays` into `hits` (cleared first), one per ray, in stream order.
    pub fn intersect(&mut self, rays: &[Ray], packing: Packing, hits: &mut Vec<Hit>) {
        if self.engine != Engine::Packet {
            let trace = if self.engine == Engine::Scalar { scalar::intersect } else { reference::intersect };
            hits.clear();
            hits.extend(rays.iter().map(|r| trace(self.scene, r)));
            return;
        }
        // Every element is written below; resizing without clearing writes only new ones.
        hits.resize(rays.len(), Hit::miss(0.0));
        let scene = self.scene;
        match packing {
            Packing::Unpacked if !traverse::prefetches(scene) => {
                let stack = self.scratch.walk_stack(wide::walk_stack(scene));
                for (ray, out) in rays.iter().zip(hits.iter_mut()) {
                    *out = wide::intersect1_on(scene, ray, stack);
                }
            }
            Packing::Unpacked => {
                // Scenes too big for the caches: rays walked in turn, each step prefetching.
                let stack = self.scratch.walk_stack(wide::interleaved_stack(scene));
                let mut valid = [NO_RAY; wide::INTERLEAVE];
                let (mut found, mut place) = ([Hit::miss(0.0); wide::INTERLEAVE], [0; wide::INTERLEAVE]);
                for (chunk, out) in rays.chunks(wide::INTERLEAVE).zip(hits.chunks_mut(wide::INTERLEAVE)) {
                    let n = valid_rays(chunk, &mut valid, &mut place);
                    for (out, ray) in out.iter_mut().zip(chunk) {
                        *out = Hit::miss(ray.t_max);
                    }
                    wide::intersect_interleaved(scene, &valid[..n], &mut found[..n], stack);
                    for (hit, &i) in found[..n].iter().zip(&place) {
                        out[i] = *hit;
                    }
                }
            }
            Packing::Group => {
                let s = &mut self.scratch;
                for (chunk, out) in rays.chunks(LANES * GROUP).zip(hits.chunks_mut(LANES * GROUP)) {
                    s.packets.clear();
                    s.packets.extend(chunk.chunks(LANES).map(Ray8::from_rays));
                    // intersect_group initialises every hit.
                    s.group_hits.resize(s.packets.len(), Hit8::miss(F8::ZERO));
                    traverse::intersect_group_on(self.isa, scene, &s.packets, &mut s.group_hits);
                    for (o, h) in out.chunks_mut(LANES).zip(&s.group_hits) {
                        h.write(o);
                    }
                }
            }
            Packing::Plain => {
                for (chunk, out) in rays.chunks(LANES).zip(hits.chunks_mut(LANES)) {
                    traverse::intersect8(scene, &Ray8::from_rays(chunk)).write(out);
                }
            }
            Packing::Sorted => {
                self.sort_stream(rays);
                let Scratch { order, packed, .. } = &self.scratch;
                for (chunk, idx) in packed.chunks(LANES).zip(order.chunks(LANES)) {
                    let h = traverse::intersect8(scene, &Ray8::from_rays(chunk));
                    for (lane, &(_, i)) in idx.iter().enumerate() {
                        hits[i as usize] = h.lane(lane);
                    }
                }
            }
        }
    }

    /// Whether each ray is blocked, into `blocked` (cleared first), in stream order.
    pub fn occluded(&mut self, rays: &[Ray], packing: Packing, blocked: &mut Vec<bool>) {
        if self.engine != Engine::Packet {
            let trace = if self.engine == Engine::Scalar { scalar::occluded } else { reference::occluded };
            blocked.clear();
            blocked.extend(rays.iter().map(|r| trace(self.scene, r)));
            return;
        }
        // Every element is written below.
        blocked.resize(rays.len(), false);
        let scene = self.scene;
        match packing {
            Packing::Unpacked if !traverse::prefetches(scene) => {
                let stack = self.scratch.walk_stack(wide::walk_stack(scene));
                for (ray, out) in rays.iter().zip(blocked.iter_mut()) {
                    *out = wide::occluded1_on(scene, ray, stack);
                }
            }
            Packing::Unpacked => {
                let stack = self.scratch.walk_stack(wide::interleaved_stack(scene));
                let mut valid = [NO_RAY; wide::INTERLEAVE];
                let (mut found, mut place) = ([false; wide::INTERLEAVE], [0; wide::INTERLEAVE]);
                for (chunk, out) in rays.chunks(wide::INTERLEAVE).zip(blocked.chunks_mut(wide::INTERLEAVE)) {
                    let n = valid_rays(chunk, &mut valid, &mut place);
                    out.fill(false);
                    wide::occluded_interleaved(scene, &valid[..n], &mut found[..n], stack);
                    for (&b, &i) in found[..n].iter().zip(&place) {
                        out[i] = b;
                    }
                }
            }
            Packing::Group => {
                let s = &mut self.scratch;
                for (chunk, out) in rays.chunks(LANES * GROUP).zip(blocked.chunks_mut(LANES * GROUP)) {
                    s.packets.clear();
                    s.packets.extend(chunk.chunks(LANES).map(Ray8::from_rays));
                    // occluded_group initialises every mask.
                    s.group_blocked.resize(s.packets.len(), 0);
                    traverse::occluded_group_on(self.isa, scene, &s.packets, &mut s.group_blocked);
                    for (o, b) in out.chunks_mut(LANES).zip(&s.group_blocked) {
                        for (lane, o) in o.iter_mut().enumerate() {
                            *o = b & (1 << lane) != 0;
                        }
                    }
                }
            }
            Packing::Plain => {
                for (chunk, out) in rays.chunks(LANES).zip(blocked.chunks_mut(LANES)) {
                    let b = traverse::occluded8(scene, &Ray8::from_rays(chunk));
                    for (lane, o) in out.iter_mut().enumerate() {
                        *o = b & (1 << lane) != 0;
                    }
                }
            }
            Packing::Sorted => {
                self.sort_stream(rays);
                let Scratch { order, packed, .. } = &self.scratch;
                for (chunk, idx) in packed.chunks(LANES).zip(order.chunks(LANES)) {
                    let b = traverse::occluded8(scene, &Ray8::from_rays(chunk));
                    for (lane, &(_, i)) in idx.iter().enumerate() {
                        blocked[i as usize] = b & (1 << lane) != 0;
                    }
                }
            }
        }
    }

    /// Fills the scratch with the stream's order by coherence key and the rays in that order.
    fn sort_stream(&mut self, rays: &[Ray]) {
        let Scratch { order, packed, .. } = &mut self.scratch;
        order.clear();
        order.extend(rays.iter().enumerate().map(|(i, r)| {
            let octant =
                (r.dir.x < 0.0) as u64 | ((r.dir.y < 0.0) as u64) << 1 | ((r.dir.z < 0.0) as u64) << 2;
            let mut cell = [0u32; 3];
            #[allow(clippy::needless_range_loop)] // three arrays indexed by axis
            for a in 0..3 {
                let q = (r.origin[a] - self.bounds_min[a]) * self.bounds_scale[a];
                cell[a] = q.clamp(0.0, 1023.0) as u32;
            }
            (octant << 30 | morton3(cell), i as u32)
        }));
        order.sort_unstable();
        packed.clear();
        packed.extend(order.iter().map(|&(_, i)| rays[i as usize]));
    }
}

/// Interleaves the low 10 bits of three coordinates into a 30-bit Morton code.
fn morton3(c: [u32; 3]) -> u64 {
    fn spread(mut x: u64) -> u64 {
        x &= 0x3ff;
        x = (x | x << 16) & 0x0300_00ff;
        x = (x | x << 8) & 0x0300_f00f;
        x = (x | x << 4) & 0x030c_30c3;
        (x | x << 2) & 0x0924_9249
    }
    spread(c[0] as u64) | spread(c[1] as u64) << 1 | spread(c[2] as u64) << 2
}

/// The packing of each ray kind a render traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Packings {
    pub primary: Packing,
    pub shadow: Packing,
    pub reflection: Packing,
}

impl Default for Packings {
    /// The fastest packing of each kind on the benchmark scenes (see docs/architecture.md).
    fn default() -> Self {
        Packings { primary: Packing::Group, shadow: Packing::Group, reflection: Packing::Group }
    }
}
