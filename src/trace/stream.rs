//! Streams of rays: the renderer hands a whole stream to an [`Engine`], which traces it and returns
//! one result per ray, in the stream's order.
//!
//! Coherent streams (primary rays, already in 4×2 pixel blocks) are packed as they come. Incoherent
//! streams (shadow and reflection rays) are sorted first by a coherence key — the direction octant,
//! then a Morton code of the origin in the scene's bounds — so that rays travelling the same way
//! from nearby points share packets; the results are scattered back to the original order. This is
//! the gather–sort–repack step of ray-stream tracing (Áfra, Benthin, Wald and Munkberg, "Local
//! Shading Coherence Extraction for SIMD-Efficient Path Tracing on CPUs", HPG 2016).

use super::packet::Ray8;
use super::{Hit, Ray, scalar, traverse};
use crate::compile::CompiledScene;
use crate::simd::LANES;

/// Which tracer runs a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// One ray at a time: the oracle.
    Scalar,
    /// Eight-ray packets.
    Packet,
}

/// Per-thread buffers reused across streams.
#[derive(Default)]
pub struct Scratch {
    order: Vec<(u64, u32)>,
    packed: Vec<Ray>,
}

/// Traces streams on one scene with one engine.
pub struct Tracer<'a> {
    pub scene: &'a CompiledScene,
    pub engine: Engine,
    /// Sort incoherent streams before packing (packet engine only).
    pub sort: bool,
    scratch: Scratch,
    bounds_min: [f32; 3],
    bounds_scale: [f32; 3],
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a CompiledScene, engine: Engine, sort: bool) -> Self {
        let root = &scene.nodes[0];
        let mut scale = [0.0; 3];
        for a in 0..3 {
            let extent = root.max[a] - root.min[a];
            scale[a] = if extent > 0.0 && extent.is_finite() {
                1023.0 / extent
            } else {
                0.0
            };
        }
        Tracer {
            scene,
            engine,
            sort,
            scratch: Scratch::default(),
            bounds_min: root.min,
            bounds_scale: scale,
        }
    }

    /// Closest hits of `rays` into `hits` (cleared first). `coherent` streams are not sorted.
    pub fn intersect(&mut self, rays: &[Ray], coherent: bool, hits: &mut Vec<Hit>) {
        hits.clear();
        match self.engine {
            Engine::Scalar => hits.extend(rays.iter().map(|r| scalar::intersect(self.scene, r))),
            Engine::Packet => {
                hits.resize(rays.len(), Hit::miss(0.0));
                if coherent || !self.sort {
                    for (chunk, out) in rays.chunks(LANES).zip(hits.chunks_mut(LANES)) {
                        let h = traverse::intersect8(self.scene, &Ray8::from_rays(chunk));
                        for (lane, o) in out.iter_mut().enumerate() {
                            *o = h.lane(lane);
                        }
                    }
                } else {
                    self.sort_stream(rays);
                    let Scratch { order, packed } = &self.scratch;
                    for (chunk, idx) in packed.chunks(LANES).zip(order.chunks(LANES)) {
                        let h = traverse::intersect8(self.scene, &Ray8::from_rays(chunk));
                        for (lane, &(_, i)) in idx.iter().enumerate() {
                            hits[i as usize] = h.lane(lane);
                        }
                    }
                }
            }
        }
    }

    /// Whether each ray is blocked, into `blocked` (cleared first).
    pub fn occluded(&mut self, rays: &[Ray], blocked: &mut Vec<bool>) {
        blocked.clear();
        match self.engine {
            Engine::Scalar => blocked.extend(rays.iter().map(|r| scalar::occluded(self.scene, r))),
            Engine::Packet => {
                blocked.resize(rays.len(), false);
                if !self.sort {
                    for (chunk, out) in rays.chunks(LANES).zip(blocked.chunks_mut(LANES)) {
                        let b = traverse::occluded8(self.scene, &Ray8::from_rays(chunk));
                        for (lane, o) in out.iter_mut().enumerate() {
                            *o = b & (1 << lane) != 0;
                        }
                    }
                } else {
                    self.sort_stream(rays);
                    let Scratch { order, packed } = &self.scratch;
                    for (chunk, idx) in packed.chunks(LANES).zip(order.chunks(LANES)) {
                        let b = traverse::occluded8(self.scene, &Ray8::from_rays(chunk));
                        for (lane, &(_, i)) in idx.iter().enumerate() {
                            blocked[i as usize] = b & (1 << lane) != 0;
                        }
                    }
                }
            }
        }
    }

    /// Fills the scratch with the stream's order by coherence key and the rays in that order.
    fn sort_stream(&mut self, rays: &[Ray]) {
        let Scratch { order, packed } = &mut self.scratch;
        order.clear();
        order.extend(rays.iter().enumerate().map(|(i, r)| {
            let octant = (r.dir.x < 0.0) as u64
                | ((r.dir.y < 0.0) as u64) << 1
                | ((r.dir.z < 0.0) as u64) << 2;
            let mut cell = [0u32; 3];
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
