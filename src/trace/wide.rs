//! Single-ray traversal of the 4-wide BVH that packet groups also read: one ray against the four
//! children of a node in one `f32x4` slab test, nearest child first, and one ray against up to
//! eight triangles of a leaf in one triangle test (Wald, Benthin and Boulos, "Getting Rid of
//! Packets: Efficient SIMD Single-Ray Traversal using Multi-branching BVHs", RT 2008; Embree's
//! BVH4 single-ray kernels do the same). For incoherent rays, where packets would run with few
//! lanes active.
//!
//! Each lane of the triangle test evaluates exactly the expressions of
//! [`super::triangle::intersect1`], and the slab test those of [`super::scalar::slab1`], so hits
//! agree with the scalar oracle bit for bit.

use super::sphere::{self, Sph};
use super::traverse::with_stack;
use super::triangle::{Ray1x8, intersect_block8, leaf_blocks};
use super::{Hit, Ray};
use crate::compile::bvh::WIDTH;
use crate::compile::instance::ObjectRay;
use crate::compile::{CompiledScene, NodeKind, WideNode};
use crate::simd::{self, F4, safe_recip1};
use crate::util::float::BOX_FAR_SCALE;

/// The ray, splatted once. A box's lower planes are reached at `(min - o_min) · inv` and its
/// upper planes at `(max - o_max) · inv`: both origins are the ray's, or, for a mesh's
/// object-space tree, the object-space origin moved by the culling pad so that every box is
/// widened by it on every side.
pub(crate) struct WideRay {
    o_min: [F4; 3],
    o_max: [F4; 3],
    inv: [F4; 3],
    t_min: F4,
}

impl WideRay {
    pub(crate) fn new(ray: &Ray) -> WideRay {
        let o = ray.origin.to_array().map(F4::splat);
        let inv = ray.dir.to_array().map(|d| F4::splat(safe_recip1(d)));
        WideRay { o_min: o, o_max: o, inv, t_min: F4::splat(ray.t_min) }
    }

    /// An object-space ray ([`ObjectRay`]) against boxes widened by its pad on every side, from
    /// `t_min` on (the parameter is the render-space ray's: the map is affine).
    pub(crate) fn padded(ray: &ObjectRay, t_min: f32) -> WideRay {
        WideRay {
            o_min: ray.o.map(|o| F4::splat(o + ray.pad)),
            o_max: ray.o.map(|o| F4::splat(o - ray.pad)),
            inv: ray.inv.map(F4::splat),
            t_min: F4::splat(t_min),
        }
    }

    /// Entry distances into the children's boxes, and the children entered within `t_max`.
    #[inline(always)]
    fn slab(&self, node: &WideNode, t_max: f32) -> (F4, u32) {
        let mut near = self.t_min;
        let mut far = F4::splat(t_max);
        for a in 0..3 {
            let t0 = (F4::new(node.min[a]) - self.o_min[a]) * self.inv[a];
            let t1 = (F4::new(node.max[a]) - self.o_max[a]) * self.inv[a];
            near = simd::max4(simd::min4(t0, t1), near);
            far = simd::min4(simd::max4(t0, t1), far);
        }
        (near, simd::le4_bits(near, far * F4::splat(BOX_FAR_SCALE)) & node.valid())
    }
}

/// Visits the leaves of `wide` (a tree of depth `depth`) below node `start` nearest first;
/// `leaf` returns false to stop.
#[inline(always)]
pub(crate) fn traverse(
    wide: &[WideNode],
    depth: usize,
    start: u32,
    wray: &WideRay,
    t_max: &mut f32,
    mut leaf_fn: impl FnMut(NodeKind, &mut f32) -> bool,
) {
    // Each level pushes at most three entries more than it pops, and the root one.
    with_stack((WIDTH - 1) * depth + 1, |stack: &mut [(u32, u32, f32)]| {
        let mut sp = 0;
        let mut current = start;
        loop {
            let node = &wide[current as usize];
            let (near, mut hits) = wray.slab(node, *t_max);
            // The nearest child entered is visited next; the others wait on the stack, farthest
            // at the bottom, with their entry distances (culled when popped beyond a closer hit).
            let mut next = None;
            if hits != 0 {
                let near = near.to_array();
                let lane = hits.trailing_zeros() as usize;
                hits &= hits - 1;
                if hits == 0 {
                    next = Some((node.child[lane], node.meta[lane]));
                } else {
                    let mut order = [(0.0f32, 0u8); WIDTH];
                    order[0] = (near[lane], lane as u8);
                    let mut n = 1;
                    while hits != 0 {
                        let lane = hits.trailing_zeros() as usize;
                        hits &= hits - 1;
                        let mut i = n;
                        while i > 0 && order[i - 1].0 > near[lane] {
                            order[i] = order[i - 1];
                            i -= 1;
                        }
                        order[i] = (near[lane], lane as u8);
                        n += 1;
                    }
                    for &(near, lane) in order[1..n].iter().rev() {
                        let lane = lane as usize;
                        stack[sp] = (node.child[lane], node.meta[lane], near);
                        sp += 1;
                    }
                    let lane = order[0].1 as usize;
                    next = Some((node.child[lane], node.meta[lane]));
                }
            }
            // Leaves on the way to the next inner node are intersected.
            loop {
                let (child, meta) = match next.take() {
                    Some(entry) => entry,
                    None => {
                        if sp == 0 {
                            return;
                        }
                        sp -= 1;
                        let (child, meta, near) = stack[sp];
                        if near > *t_max * BOX_FAR_SCALE {
                            continue;
                        }
                        (child, meta)
                    }
                };
                match WideNode::kind_of(child, meta) {
                    NodeKind::Inner { left, .. } => {
                        current = left;
                        break;
                    }
                    leaf => {
                        if !leaf_fn(leaf, t_max) {
                            return;
                        }
                    }
                }
            }
        }
    })
}

/// Closest hit of one ray through the 4-wide BVH.
pub fn intersect1(scene: &CompiledScene, ray: &Ray) -> Hit {
    if !ray.is_valid() {
        return Hit::miss(ray.t_max);
    }
    intersect_from(scene, 0, ray, Hit::miss(ray.t_max))
}

/// The closest of `hit` and the hits of `ray` in the subtree of wide node `start` (boxes culled
/// beyond `hit.t`). `ray` must be valid. Packet traversal finishes its last lanes here.
#[inline(always)]
pub(crate) fn intersect_from(scene: &CompiledScene, start: u32, ray: &Ray, mut hit: Hit) -> Hit {
    let base = scene.triangle_count() as u32;
    let r8 =
        Ray1x8::new(scene.triangles.mode, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max);
    let mut t_max = hit.t;
    let wray = WideRay::new(ray);
    traverse(&scene.wide, scene.wide_depth, start, &wray, &mut t_max, |kind, t_max| {
        match kind {
            NodeKind::Triangles { first, count } => intersect_triangles(scene, first, count, &r8, &mut hit),
            NodeKind::Spheres { first, count } => {
                let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
                for i in first..first + count {
                    let s = Sph::load(&scene.spheres, i as usize);
                    if let Some(t) = sphere::intersect1(&s, o, d, ray.t_min, ray.t_max) {
                        if hit.beaten_by(t, base + i, scene) {
                            hit = Hit { t, prim: base + i, u: 0.0, v: 0.0 };
                        }
                    }
                }
            }
            NodeKind::Instance { index } => super::instance::intersect_wide(scene, index, ray, &mut hit),
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        }
        *t_max = hit.t;
        true
    });
    hit
}

/// The closest of `hit` and the hits of `ray` on triangles `first..first + count` (a leaf),
/// tested up to eight at a time.
#[inline(always)]
pub(crate) fn intersect_triangles(
    scene: &CompiledScene,
    first: u32,
    count: u32,
    ray: &Ray1x8,
    hit: &mut Hit,
) {
    let leaf = first as usize..(first + count) as usize;
    for (base, block, lanes) in leaf_blocks(&scene.triangles, leaf) {
        let (mut lanes, t, u, v) = intersect_block8(block, lanes, ray);
        let (t, u, v) = (t.to_array(), u.to_array(), v.to_array());
        while lanes != 0 {
            let lane = lanes.trailing_zeros() as usize;
            lanes &= lanes - 1;
            let prim = (base + lane) as u32;
            if hit.beaten_by(t[lane], prim, scene) {
                *hit = Hit { t: t[lane], prim, u: u[lane], v: v[lane] };
            }
        }
    }
}

/// Whether `ray` hits any of triangles `first..first + count` (a leaf) within its interval.
#[inline(always)]
pub(crate) fn occluded_triangles(scene: &CompiledScene, first: u32, count: u32, ray: &Ray1x8) -> bool {
    let leaf = first as usize..(first + count) as usize;
    leaf_blocks(&scene.triangles, leaf).any(|(_, block, lanes)| intersect_block8(block, lanes, ray).0 != 0)
}

/// Whether anything lies on the ray within `(t_min, t_max)`, through the 4-wide BVH.
pub fn occluded1(scene: &CompiledScene, ray: &Ray) -> bool {
    if !ray.is_valid() {
        return false;
    }
    let mut blocked = false;
    let r8 =
        Ray1x8::new(scene.triangles.mode, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max);
    let mut t_max = ray.t_max;
    let wray = WideRay::new(ray);
    traverse(&scene.wide, scene.wide_depth, 0, &wray, &mut t_max, |kind, _| {
        blocked = match kind {
            NodeKind::Triangles { first, count } => occluded_triangles(scene, first, count, &r8),
            NodeKind::Spheres { first, count } => (first..first + count).any(|i| {
                let s = Sph::load(&scene.spheres, i as usize);
                sphere::intersect1(&s, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max)
                    .is_some()
            }),
            NodeKind::Instance { index } => super::instance::occluded_wide(scene, index, ray),
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        };
        !blocked
    });
    blocked
}
