//! Single-ray traversal of the 8-wide BVH: one ray against all eight children of a node in one
//! `f32x8` slab test, nearest child first, and one ray against up to eight triangles of a leaf in
//! one triangle test (Wald, Benthin and Boulos, "Getting Rid of Packets: Efficient SIMD
//! Single-Ray Traversal using Multi-branching BVHs", RT 2008; Embree's BVH8 single-ray kernels do
//! the same). For incoherent rays, where packets would run with few lanes active.
//!
//! Each lane of the triangle test evaluates exactly the expressions of
//! [`super::triangle::intersect1`], and the slab test those of [`super::scalar::slab1`], so hits
//! agree with the scalar oracle bit for bit.

use super::sphere::{self, Sph};
use super::traverse::with_stack;
use super::{Hit, Ray};
use crate::compile::{CompiledScene, NodeKind, TriangleSoa, WIDE_LEAF, WideNode};
use crate::simd::{self, F8, LANES, bits, safe_recip1};
use crate::util::float::BOX_FAR_SCALE;

/// The ray, splatted once.
struct WideRay {
    o: [F8; 3],
    inv: [F8; 3],
    t_min: F8,
}

impl WideRay {
    fn new(ray: &Ray) -> WideRay {
        let inv = ray.dir.to_array().map(safe_recip1);
        WideRay {
            o: [F8::splat(ray.origin.x), F8::splat(ray.origin.y), F8::splat(ray.origin.z)],
            inv: [F8::splat(inv[0]), F8::splat(inv[1]), F8::splat(inv[2])],
            t_min: F8::splat(ray.t_min),
        }
    }

    /// Entry distances into the children's boxes, and the children entered within `t_max`.
    #[inline(always)]
    fn slab(&self, node: &WideNode, t_max: f32) -> (F8, u32) {
        let mut near = self.t_min;
        let mut far = F8::splat(t_max);
        for a in 0..3 {
            let t0 = (F8::new(node.min[a]) - self.o[a]) * self.inv[a];
            let t1 = (F8::new(node.max[a]) - self.o[a]) * self.inv[a];
            near = simd::max(simd::min(t0, t1), near);
            far = simd::min(simd::max(t0, t1), far);
        }
        (near, bits(simd::le(near, far * F8::splat(BOX_FAR_SCALE))) & node.valid)
    }
}

/// One ray against triangles `first..first + count` (at most eight) of the arrays: the lanes that
/// hit within `(t_min, t_max)`, and their `t, u, v` ([`super::triangle::intersect_soa8`]).
#[inline(always)]
fn triangles8(tris: &TriangleSoa, first: usize, count: usize, ray: &Ray) -> (u32, F8, F8, F8) {
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    super::triangle::intersect_soa8(tris, first, count, o, d, ray.t_min, ray.t_max)
}

/// Visits leaves nearest first; `leaf` returns false to stop.
#[inline(always)]
fn traverse(
    scene: &CompiledScene,
    ray: &Ray,
    t_max: &mut f32,
    mut leaf: impl FnMut(NodeKind, &mut f32) -> bool,
) {
    let wray = WideRay::new(ray);
    let wide = &scene.wide;
    // Each level pushes at most seven entries more than it pops, and the root one.
    with_stack(7 * scene.wide_depth + 1, |stack: &mut [(u32, f32)]| {
        let mut sp = 0;
        let mut current = 0u32;
        loop {
            let node = &wide[current as usize];
            let (near, mut hits) = wray.slab(node, *t_max);
            let near = near.to_array();
            // Children entered, nearest first: push the rest, farthest first, and go on with the
            // nearest inner child (leaves are handled in order at once).
            let mut order = [(0.0f32, 0u32); LANES];
            let mut n = 0;
            while hits != 0 {
                let lane = hits.trailing_zeros() as usize;
                hits &= hits - 1;
                let mut i = n;
                while i > 0 && order[i - 1].0 > near[lane] {
                    order[i] = order[i - 1];
                    i -= 1;
                }
                order[i] = (near[lane], node.child[lane]);
                n += 1;
            }
            for k in (0..n).rev() {
                stack[sp] = (order[k].1, order[k].0);
                sp += 1;
            }
            // Next node: pop until an inner node entered before the current hit; leaves on the way
            // are intersected.
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (child, near) = stack[sp];
                if near > *t_max * BOX_FAR_SCALE {
                    continue;
                }
                if child & WIDE_LEAF != 0 {
                    if !leaf(scene.nodes[(child & !WIDE_LEAF) as usize].kind(), t_max) {
                        return;
                    }
                } else {
                    current = child;
                    break;
                }
            }
        }
    })
}

/// Closest hit of one ray through the 8-wide BVH.
pub fn intersect1(scene: &CompiledScene, ray: &Ray) -> Hit {
    let mut hit = Hit::miss(ray.t_max);
    if !ray.is_valid() {
        return hit;
    }
    let base = scene.triangle_count() as u32;
    let mut t_max = ray.t_max;
    traverse(scene, ray, &mut t_max, |kind, t_max| {
        match kind {
            NodeKind::Triangles { first, count } => {
                let mut start = first as usize;
                let end = (first + count) as usize;
                while start < end {
                    let (mut lanes, t, u, v) = triangles8(&scene.triangles, start, end - start, ray);
                    let (t, u, v) = (t.to_array(), u.to_array(), v.to_array());
                    while lanes != 0 {
                        let lane = lanes.trailing_zeros() as usize;
                        lanes &= lanes - 1;
                        let prim = (start + lane) as u32;
                        if hit.beaten_by(t[lane], prim) {
                            hit = Hit { t: t[lane], prim, u: u[lane], v: v[lane] };
                        }
                    }
                    start += LANES;
                }
            }
            NodeKind::Spheres { first, count } => {
                let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
                for i in first..first + count {
                    let s = Sph::load(&scene.spheres, i as usize);
                    if let Some(t) = sphere::intersect1(&s, o, d, ray.t_min, ray.t_max) {
                        if hit.beaten_by(t, base + i) {
                            hit = Hit { t, prim: base + i, u: 0.0, v: 0.0 };
                        }
                    }
                }
            }
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        }
        *t_max = hit.t;
        true
    });
    hit
}

/// Whether anything lies on the ray within `(t_min, t_max)`, through the 8-wide BVH.
pub fn occluded1(scene: &CompiledScene, ray: &Ray) -> bool {
    if !ray.is_valid() {
        return false;
    }
    let mut blocked = false;
    let mut t_max = ray.t_max;
    traverse(scene, ray, &mut t_max, |kind, _| {
        blocked = match kind {
            NodeKind::Triangles { first, count } => {
                let (mut start, end) = (first as usize, (first + count) as usize);
                let mut any = false;
                while start < end && !any {
                    any = triangles8(&scene.triangles, start, end - start, ray).0 != 0;
                    start += LANES;
                }
                any
            }
            NodeKind::Spheres { first, count } => (first..first + count).any(|i| {
                let s = Sph::load(&scene.spheres, i as usize);
                sphere::intersect1(&s, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max)
                    .is_some()
            }),
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        };
        !blocked
    });
    blocked
}
