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
use super::{Closest, Hit, Ray};
use crate::compile::bvh::WIDTH;
use crate::compile::instance::ObjectRay;
use crate::compile::{CompiledScene, NodeKind, WideNode};
use crate::simd::{self, F4, F8, safe_recip1};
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
            let (entry, exit) = simd::slab_axis4(t0, t1);
            near = simd::max4(entry, near);
            far = simd::min4(exit, far);
        }
        (near, simd::le4_bits(near, far * F4::splat(BOX_FAR_SCALE)) & node.valid())
    }
}

/// Stack entries one ray's walk of a tree of depth `depth` needs: each level pushes at most
/// three entries more than it pops, and the root one.
#[inline(always)]
fn walk_depth(depth: usize) -> usize {
    (WIDTH - 1) * depth + 1
}

/// One ray's place in a walk of a wide tree, nearest child first: what it visits next
/// (`pending`), and the children entered but not yet visited, farthest at the bottom, with their
/// entry distances (culled when popped beyond a closer hit).
pub(crate) struct Walk<'s> {
    pub(crate) pending: Option<NodeKind>,
    stack: &'s mut [(u32, u32, f32)],
    sp: usize,
}

impl<'s> Walk<'s> {
    /// A walk from wide node `start`, on a stack of at least [`walk_depth`] entries.
    #[inline(always)]
    pub(crate) fn new(start: u32, stack: &'s mut [(u32, u32, f32)]) -> Walk<'s> {
        Walk { pending: Some(NodeKind::Inner { left: start, axis: 0 }), stack, sp: 0 }
    }

    /// Tests the children of `node` (the pending inner node): the nearest entered is visited
    /// next, the others are stacked; none entered, the walk goes on from the stack.
    #[inline(always)]
    pub(crate) fn open(&mut self, node: &WideNode, wray: &WideRay, t_max: f32) {
        let (near, mut hits) = wray.slab(node, t_max);
        if hits == 0 {
            return self.pop(t_max);
        }
        let near = near.to_array();
        let lane = hits.trailing_zeros() as usize;
        hits &= hits - 1;
        if hits == 0 {
            self.pending = Some(node.kind(lane));
            return;
        }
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
            self.stack[self.sp] = (node.child[lane], node.meta[lane], near);
            self.sp += 1;
        }
        self.pending = Some(node.kind(order[0].1 as usize));
    }

    /// Visits what is pending: an inner node is opened; a leaf goes to `leaf`, which may lower
    /// `t_max` and returns false to end the walk. Returns whether anything is pending after.
    #[inline(always)]
    pub(crate) fn step(
        &mut self,
        wide: &[WideNode],
        wray: &WideRay,
        t_max: &mut f32,
        leaf: impl FnOnce(NodeKind, &mut f32) -> bool,
    ) -> bool {
        match self.pending {
            None => {}
            Some(NodeKind::Inner { left, .. }) => self.open(&wide[left as usize], wray, *t_max),
            Some(kind) => {
                if leaf(kind, t_max) {
                    self.pop(*t_max);
                } else {
                    self.pending = None;
                }
            }
        }
        self.pending.is_some()
    }

    /// Goes on from the stack: the nearest stacked child not beyond `t_max`, or the end.
    #[inline(always)]
    pub(crate) fn pop(&mut self, t_max: f32) {
        self.pending = None;
        while self.sp > 0 {
            self.sp -= 1;
            let (child, meta, near) = self.stack[self.sp];
            if near <= t_max * BOX_FAR_SCALE {
                self.pending = Some(WideNode::kind_of(child, meta));
                return;
            }
        }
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
    leaf_fn: impl FnMut(NodeKind, &mut f32) -> bool,
) {
    with_stack(walk_depth(depth), |stack: &mut [(u32, u32, f32)]| {
        traverse_on(wide, stack, start, wray, t_max, leaf_fn)
    })
}

/// [`traverse`] on a stack of the caller's, of at least [`walk_stack`] entries.
#[inline(always)]
pub(crate) fn traverse_on(
    wide: &[WideNode],
    stack: &mut [(u32, u32, f32)],
    start: u32,
    wray: &WideRay,
    t_max: &mut f32,
    mut leaf_fn: impl FnMut(NodeKind, &mut f32) -> bool,
) {
    let mut walk = Walk::new(start, stack);
    while walk.step(wide, wray, t_max, &mut leaf_fn) {}
}

/// Stack entries one ray's walk of the scene's wide tree needs.
pub(crate) fn walk_stack(scene: &CompiledScene) -> usize {
    walk_depth(scene.wide_depth)
}

/// Closest hit of one ray through the 4-wide BVH.
pub fn intersect1(scene: &CompiledScene, ray: &Ray) -> Hit {
    with_stack(walk_stack(scene), |stack| intersect1_on(scene, ray, stack))
}

/// [`intersect1`] on a stack of the caller's, of at least [`walk_stack`] entries.
#[inline(always)]
pub(crate) fn intersect1_on(scene: &CompiledScene, ray: &Ray, stack: &mut [(u32, u32, f32)]) -> Hit {
    if !ray.is_valid() {
        return Hit::miss(ray.t_max);
    }
    intersect_from(scene, 0, ray, Closest::for_ray(scene, ray), stack).hit
}

/// The closest of `closest` and the hits of `ray` in the subtree of wide node `start` (boxes
/// culled beyond `closest.t_far`), on a stack of the caller's of at least [`walk_stack`]
/// entries. `ray` must be valid.
#[inline(always)]
pub(crate) fn intersect_from(
    scene: &CompiledScene,
    start: u32,
    ray: &Ray,
    mut closest: Closest,
    stack: &mut [(u32, u32, f32)],
) -> Closest {
    let r8 = ray1x8(scene, ray);
    let mut t_max = closest.t_far;
    let wray = WideRay::new(ray);
    traverse_on(&scene.wide, stack, start, &wray, &mut t_max, |kind, t_max| {
        intersect_leaf(scene, kind, ray, &r8, &mut closest);
        *t_max = closest.t_far;
        true
    });
    closest
}

/// The closest of `closest` and the hits of `ray` (`r8` made from it) in leaf `kind`.
#[inline(always)]
fn intersect_leaf(scene: &CompiledScene, kind: NodeKind, ray: &Ray, r8: &Ray1x8, closest: &mut Closest) {
    match kind {
        NodeKind::Triangles { first, count } => intersect_triangles(scene, first, count, r8, closest),
        NodeKind::Spheres { first, count } => {
            let base = scene.triangle_count() as u32;
            let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
            for i in first..first + count {
                let s = Sph::load(&scene.spheres, i as usize);
                if let Some(t) = sphere::intersect1(&s, o, d, ray.t_min, ray.t_max) {
                    closest.offer(scene, t, t, base + i, 0.0, 0.0);
                }
            }
        }
        NodeKind::Instance { index } => super::instance::intersect_wide(scene, index, ray, closest),
        NodeKind::Inner { .. } => unreachable!("leaves only"),
    }
}

/// Rays walked in turn by [`intersect_interleaved`] and [`occluded_interleaved`]. Against each
/// ray walked alone, best / median of three rounds, copies-beast's and bumpy-1m's reflection
/// rays ran 1.05–1.12× faster with 4 and 1.10–1.19× with 8 (docs/performance-log.md).
pub const INTERLEAVE: usize = 8;

/// Closest hits of up to [`INTERLEAVE`] valid rays: [`intersect1`] of each, the rays walked in
/// turn, a node or leaf of each at a time, each step ending with a prefetch of what that ray
/// visits next (`walk_interleaved`). `stack` is scratch of at least [`interleaved_stack`]
/// entries.
pub fn intersect_interleaved(
    scene: &CompiledScene,
    rays: &[Ray],
    hits: &mut [Hit],
    stack: &mut [(u32, u32, f32)],
) {
    assert!(rays.len() <= INTERLEAVE && hits.len() == rays.len());
    let mut closest: [Closest; INTERLEAVE] = std::array::from_fn(|i| match rays.get(i) {
        Some(r) => Closest::for_ray(scene, r),
        None => Closest::miss(0.0, 0.0),
    });
    walk_interleaved(scene, rays, stack, |i, kind, r8, t_max| {
        intersect_leaf(scene, kind, &rays[i], r8, &mut closest[i]);
        *t_max = closest[i].t_far;
        true
    });
    for (hit, c) in hits.iter_mut().zip(&closest) {
        *hit = c.hit;
    }
}

/// Whether each of up to [`INTERLEAVE`] valid rays is blocked: [`occluded1`] of each, the rays
/// walked in turn as in [`intersect_interleaved`], with a `stack` as there.
pub fn occluded_interleaved(
    scene: &CompiledScene,
    rays: &[Ray],
    blocked: &mut [bool],
    stack: &mut [(u32, u32, f32)],
) {
    assert!(rays.len() <= INTERLEAVE && blocked.len() == rays.len());
    blocked.fill(false);
    walk_interleaved(scene, rays, stack, |i, kind, r8, _| {
        blocked[i] = occluded_leaf(scene, kind, &rays[i], r8);
        !blocked[i]
    });
}

/// Walks up to [`INTERLEAVE`] valid rays through the scene's wide tree in turn, one node or leaf
/// of each at a time, each step ending with a prefetch of what that ray visits next: while one
/// ray's node is on its way from memory, the others work on theirs (group prefetching: Chen,
/// Ailamaki, Gibbons and Mowry, "Improving Hash Join Performance through Prefetching", ICDE
/// 2004). `leaf(i, kind, r8, t_max)` tests ray `i` (`r8` its terms for the leaf test) against a
/// leaf, may lower its `t_max`, and returns false to end its walk. Each ray visits what it would
/// alone ([`traverse`]), in the same order.
#[inline(always)]
fn walk_interleaved(
    scene: &CompiledScene,
    rays: &[Ray],
    stack: &mut [(u32, u32, f32)],
    mut leaf: impl FnMut(usize, NodeKind, &Ray1x8, &mut f32) -> bool,
) {
    let n = rays.len();
    if n == 0 {
        return;
    }
    let mut stacks = stack.chunks_mut(walk_stack(scene));
    let mut walks: [Walk; INTERLEAVE] = std::array::from_fn(|i| {
        let mut walk = Walk::new(0, stacks.next().expect("a stack per walk"));
        if i >= n {
            walk.pending = None;
        }
        walk
    });
    let wrays: [WideRay; INTERLEAVE] = std::array::from_fn(|i| WideRay::new(&rays[i.min(n - 1)]));
    let r8: [Ray1x8; INTERLEAVE] = std::array::from_fn(|i| ray1x8(scene, &rays[i.min(n - 1)]));
    let mut t_max: [f32; INTERLEAVE] = std::array::from_fn(|i| rays[i.min(n - 1)].t_max);
    let mut live = (1u32 << n) - 1;
    while live != 0 {
        let mut m = live;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let walk = &mut walks[i];
            walk.step(&scene.wide, &wrays[i], &mut t_max[i], |kind, t| leaf(i, kind, &r8[i], t));
            match walk.pending {
                Some(next) => super::traverse::prefetch_child(scene, next),
                None => live &= !(1 << i),
            }
        }
    }
}

/// Stack entries [`intersect_interleaved`] needs for `scene`.
pub fn interleaved_stack(scene: &CompiledScene) -> usize {
    walk_stack(scene) * INTERLEAVE
}

/// The closest of `closest` and the hits of `ray` on triangles `first..first + count` (a
/// leaf), tested up to eight at a time.
#[inline(always)]
pub(crate) fn intersect_triangles(
    scene: &CompiledScene,
    first: u32,
    count: u32,
    ray: &Ray1x8,
    closest: &mut Closest,
) {
    let leaf = first as usize..(first + count) as usize;
    for (base, block, lanes) in leaf_blocks(&scene.triangles, leaf) {
        offer_block(scene, intersect_block8(block, lanes, ray), base as u32, closest);
    }
}

/// Offers the hits of one block ([`intersect_block8`]'s answer; lane `i` is primitive
/// `prim0 + i`) to `closest`, in lane order.
#[inline(always)]
pub(crate) fn offer_block(
    scene: &CompiledScene,
    (mut lanes, t, u, v, t_far): (u32, F8, F8, F8, F8),
    prim0: u32,
    closest: &mut Closest,
) {
    let (t, u, v, t_far) = (t.to_array(), u.to_array(), v.to_array(), t_far.to_array());
    while lanes != 0 {
        let lane = lanes.trailing_zeros() as usize;
        lanes &= lanes - 1;
        closest.offer(scene, t[lane], t_far[lane], prim0 + lane as u32, u[lane], v[lane]);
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
    with_stack(walk_stack(scene), |stack| occluded1_on(scene, ray, stack))
}

/// [`occluded1`] on a stack of the caller's, of at least [`walk_stack`] entries.
#[inline(always)]
pub(crate) fn occluded1_on(scene: &CompiledScene, ray: &Ray, stack: &mut [(u32, u32, f32)]) -> bool {
    if !ray.is_valid() {
        return false;
    }
    let mut blocked = false;
    let r8 = ray1x8(scene, ray);
    let mut t_max = ray.t_max;
    let wray = WideRay::new(ray);
    traverse_on(&scene.wide, stack, 0, &wray, &mut t_max, |kind, _| {
        blocked = occluded_leaf(scene, kind, ray, &r8);
        !blocked
    });
    blocked
}

/// Whether leaf `kind` blocks `ray` (`r8` made from it) within its interval.
#[inline(always)]
fn occluded_leaf(scene: &CompiledScene, kind: NodeKind, ray: &Ray, r8: &Ray1x8) -> bool {
    match kind {
        NodeKind::Triangles { first, count } => occluded_triangles(scene, first, count, r8),
        NodeKind::Spheres { first, count } => (first..first + count).any(|i| {
            let s = Sph::load(&scene.spheres, i as usize);
            sphere::intersect1(&s, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max).is_some()
        }),
        NodeKind::Instance { index } => super::instance::occluded_wide(scene, index, ray),
        NodeKind::Inner { .. } => unreachable!("leaves only"),
    }
}

/// `ray`'s terms for the leaf test.
#[inline(always)]
fn ray1x8(scene: &CompiledScene, ray: &Ray) -> Ray1x8 {
    Ray1x8::new(scene.triangles.mode, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max)
}
