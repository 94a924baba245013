//! Packet traversal of the BVH: eight rays visit a node together when any of them enters it
//! (Wald, Slusallek, Benthin and Wagner, "Interactive Rendering with Coherent Ray Tracing",
//! EG 2001), children ordered by the direction of the first active ray.
//!
//! Every lane computes exactly what the scalar path computes for its ray, so the results agree
//! with [`super::scalar`] bit for bit; only the order of visits differs, and [`Hit::beaten_by`]
//! makes the closest hit independent of that order.

use super::packet::{FULL, Hit8, Ray8};
use super::scalar::BOX_FAR_SCALE;
use super::sphere::{self, Sph};
use super::triangle::{self, Leaf};
use crate::compile::{CompiledScene, Node, NodeKind};
use crate::simd::{self, F8, I8, M8, V3x8, bits, mask_from_bits, max1, min1};

/// Lanes entering the node's box within `[t_min, t_max]`.
#[inline(always)]
fn slab8(node: &Node, ray: &Ray8, t_max: F8) -> M8 {
    let o = &ray.origin;
    let inv = &ray.inv_dir;
    let axis = |min: f32, max: f32, o: F8, inv: F8| {
        let t0 = (F8::splat(min) - o) * inv;
        let t1 = (F8::splat(max) - o) * inv;
        (simd::min(t0, t1), simd::max(t0, t1))
    };
    let (nx, fx) = axis(node.min[0], node.max[0], o.x, inv.x);
    let (ny, fy) = axis(node.min[1], node.max[1], o.y, inv.y);
    let (nz, fz) = axis(node.min[2], node.max[2], o.z, inv.z);
    let near = simd::max(nz, simd::max(ny, simd::max(nx, ray.t_min)));
    let far = simd::min(fz, simd::min(fy, simd::min(fx, t_max)));
    simd::le(near, far * F8::splat(BOX_FAR_SCALE))
}

/// The lanes of `lanes` that enter the node's box within `[t_min, t_max]`, as bits. Not inlined
/// into [`intersect_group`], which tests packets from several places: one shared copy keeps its
/// loops small (inlined, scene7's primary rays ran 19% slower for 20% fewer instructions;
/// [`occluded_group`] runs faster with the test inlined).
#[inline(never)]
fn entering(node: &Node, ray: &Ray8, t_max: F8, lanes: u32) -> u32 {
    bits(slab8(node, ray, t_max)) & lanes
}

/// A node's planes relative to an origin shared by every active ray of a group: `b − o` for the
/// min planes (0–2) and the max planes (3–5), computed once per node visit for all the packets
/// tested against it. Each lane of [`slab8`] computes the same `b − o`, so the results agree.
#[derive(Clone, Copy)]
struct Relative([f32; 6]);

impl Relative {
    #[inline(always)]
    fn new(node: &Node, o: [f32; 3]) -> Relative {
        let (a, b) = (node.min, node.max);
        Relative([a[0] - o[0], a[1] - o[1], a[2] - o[2], b[0] - o[0], b[1] - o[1], b[2] - o[2]])
    }
}

/// [`slab8`] for a packet whose active lanes all start at the origin of `rel`.
#[inline(always)]
fn slab8_relative(rel: &Relative, ray: &Ray8, t_max: F8) -> M8 {
    let inv = &ray.inv_dir;
    let d = &rel.0;
    let axis = |lo: f32, hi: f32, inv: F8| {
        let (t0, t1) = (F8::splat(lo) * inv, F8::splat(hi) * inv);
        (simd::min(t0, t1), simd::max(t0, t1))
    };
    let (nx, fx) = axis(d[0], d[3], inv.x);
    let (ny, fy) = axis(d[1], d[4], inv.y);
    let (nz, fz) = axis(d[2], d[5], inv.z);
    let near = simd::max(nz, simd::max(ny, simd::max(nx, ray.t_min)));
    let far = simd::min(fz, simd::min(fy, simd::min(fx, t_max)));
    simd::le(near, far * F8::splat(BOX_FAR_SCALE))
}

/// [`entering`] for a packet whose active lanes all start at the origin of `rel`.
#[inline(never)]
fn entering_relative(rel: &Relative, ray: &Ray8, t_max: F8, lanes: u32) -> u32 {
    bits(slab8_relative(rel, ray, t_max)) & lanes
}

/// Runs `f` with a traversal stack deep enough for the scene's BVH.
#[inline(always)]
pub(crate) fn with_stack<T: Copy + Default, R>(depth: usize, f: impl FnOnce(&mut [T]) -> R) -> R {
    // Sized tiers, so that shallow trees do not pay for clearing a deep stack.
    match depth + 2 {
        0..=32 => f(&mut [T::default(); 32]),
        33..=64 => f(&mut [T::default(); 64]),
        65..=256 => f(&mut [T::default(); 256]),
        n => f(&mut vec![T::default(); n]),
    }
}

/// Direction sign of the first active lane along `axis`.
#[inline(always)]
fn first_negative(ray: &Ray8, active: u32, axis: u32) -> bool {
    let lane = active.trailing_zeros() as usize;
    let d = match axis {
        0 => &ray.dir.x,
        1 => &ray.dir.y,
        _ => &ray.dir.z,
    };
    d.as_array()[lane] < 0.0
}

/// Closest hits of eight rays.
pub fn intersect8(scene: &CompiledScene, ray: &Ray8) -> Hit8 {
    let mut hit = Hit8::miss(ray.t_max);
    if ray.active == 0 {
        return hit;
    }
    let active = mask_from_bits(ray.active);
    let base = scene.triangle_count() as i32;
    with_stack(scene.bvh_depth, |stack: &mut [u32]| {
        let mut sp = 1;
        stack[0] = 0;
        while sp > 0 {
            sp -= 1;
            let node = &scene.nodes[stack[sp] as usize];
            let m = slab8(node, ray, hit.t) & active;
            let lanes = bits(m);
            if lanes == 0 {
                continue;
            }
            match node.kind() {
                NodeKind::Inner { left, axis } => {
                    let right_first = first_negative(ray, lanes, axis);
                    stack[sp] = if right_first { left } else { left + 1 };
                    stack[sp + 1] = if right_first { left + 1 } else { left };
                    sp += 2;
                }
                NodeKind::Triangles { first, count } => {
                    let leaf = Leaf::new(&scene.triangles, first as usize..(first + count) as usize);
                    triangle::intersect8(&leaf, ray, lanes, |i, h, t, u, v| {
                        accept(&mut hit, h, t, I8::splat(i as i32), u, v);
                        lanes
                    });
                }
                NodeKind::Spheres { first, count } => {
                    for i in first..first + count {
                        let s = Sph::load(&scene.spheres, i as usize);
                        let (h, t) = sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                        let prim = I8::splat(base + i as i32);
                        accept(&mut hit, h & m, t, prim, F8::ZERO, F8::ZERO);
                    }
                }
            }
        }
    });
    hit
}

/// Keeps the candidates that beat the current hits: smaller `t`, or equal `t` and smaller id.
#[inline(always)]
fn accept(hit: &mut Hit8, candidate: M8, t: F8, prim: I8, u: F8, v: F8) {
    let better = simd::lt(t, hit.t) | (simd::eq(t, hit.t) & simd::lt_i(prim, hit.prim));
    let take = candidate & better;
    if bits(take) == 0 {
        return;
    }
    hit.t = simd::select(take, t, hit.t);
    hit.prim = simd::select_i(take, prim, hit.prim);
    hit.u = simd::select(take, u, hit.u);
    hit.v = simd::select(take, v, hit.v);
}

/// Which of eight rays are blocked within their `(t_min, t_max)`: bit `i` for lane `i`.
/// Stops as soon as every active lane is blocked.
pub fn occluded8(scene: &CompiledScene, ray: &Ray8) -> u32 {
    let mut blocked = 0u32;
    if ray.active == 0 {
        return 0;
    }
    with_stack(scene.bvh_depth, |stack: &mut [u32]| {
        let mut sp = 1;
        stack[0] = 0;
        while sp > 0 {
            sp -= 1;
            let node = &scene.nodes[stack[sp] as usize];
            let open = ray.active & !blocked;
            let lanes = bits(slab8(node, ray, ray.t_max)) & open;
            if lanes == 0 {
                continue;
            }
            let m = mask_from_bits(lanes);
            match node.kind() {
                NodeKind::Inner { left, axis } => {
                    let right_first = first_negative(ray, lanes, axis);
                    stack[sp] = if right_first { left } else { left + 1 };
                    stack[sp + 1] = if right_first { left + 1 } else { left };
                    sp += 2;
                }
                NodeKind::Triangles { first, count } => {
                    let leaf = Leaf::new(&scene.triangles, first as usize..(first + count) as usize);
                    triangle::intersect8(&leaf, ray, lanes, |_, h, _, _, _| {
                        blocked |= bits(h);
                        lanes & !blocked
                    });
                    if blocked == ray.active {
                        return;
                    }
                }
                NodeKind::Spheres { first, count } => {
                    for i in first..first + count {
                        let s = Sph::load(&scene.spheres, i as usize);
                        let (h, _) = sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                        blocked |= bits(h & m);
                        if blocked == ray.active {
                            return;
                        }
                    }
                }
            }
        }
    });
    blocked
}

/// Conservative bounds of a group of packets: the ranges of their origins, inverse directions and
/// intervals, for culling a node for every ray of the group with one test.
#[derive(Clone, Copy, Debug)]
struct GroupBounds {
    o_lo: [f32; 3],
    o_hi: [f32; 3],
    inv_lo: [f32; 3],
    inv_hi: [f32; 3],
    t_min_lo: f32,
    t_max_hi: f32,
    /// The origin of every active ray, if they share one (a pinhole camera's primary rays).
    origin: Option<[f32; 3]>,
}

impl GroupBounds {
    fn of(rays: &[Ray8]) -> GroupBounds {
        let (inf, ninf) = (F8::splat(f32::INFINITY), F8::splat(f32::NEG_INFINITY));
        let mut lo = [inf; 8];
        let mut hi = [ninf; 8];
        for r in rays {
            let values =
                [r.origin.x, r.origin.y, r.origin.z, r.inv_dir.x, r.inv_dir.y, r.inv_dir.z, r.t_min, r.t_max];
            if r.active == FULL {
                for (k, v) in values.into_iter().enumerate() {
                    lo[k] = simd::min(v, lo[k]);
                    hi[k] = simd::max(v, hi[k]);
                }
            } else {
                let m = mask_from_bits(r.active);
                for (k, v) in values.into_iter().enumerate() {
                    lo[k] = simd::min(simd::select(m, v, inf), lo[k]);
                    hi[k] = simd::max(simd::select(m, v, ninf), hi[k]);
                }
            }
        }
        let low = |k: usize| lo[k].to_array().into_iter().fold(f32::INFINITY, f32::min);
        let high = |k: usize| hi[k].to_array().into_iter().fold(f32::NEG_INFINITY, f32::max);
        let (o_lo, o_hi) = ([low(0), low(1), low(2)], [high(0), high(1), high(2)]);
        GroupBounds {
            origin: (o_lo == o_hi).then_some(o_lo),
            o_lo: [low(0), low(1), low(2)],
            o_hi: [high(0), high(1), high(2)],
            inv_lo: [low(3), low(4), low(5)],
            inv_hi: [high(3), high(4), high(5)],
            t_min_lo: low(6),
            t_max_hi: high(7),
        }
    }

    /// True only if no ray of the group can enter the node's box: interval arithmetic over the
    /// slab test. Correctly rounded operations are monotone, so each interval end bounds the
    /// rounded value every ray computes, and the test is exact in its conservativeness.
    #[inline(always)]
    fn misses(&self, node: &Node) -> bool {
        let mut near = self.t_min_lo;
        let mut far = self.t_max_hi;
        for a in 0..3 {
            let span = |b: f32| {
                let (d_lo, d_hi) = (b - self.o_hi[a], b - self.o_lo[a]);
                let p = [
                    d_lo * self.inv_lo[a],
                    d_lo * self.inv_hi[a],
                    d_hi * self.inv_lo[a],
                    d_hi * self.inv_hi[a],
                ];
                (p[0].min(p[1]).min(p[2].min(p[3])), p[0].max(p[1]).max(p[2].max(p[3])))
            };
            let (lo0, hi0) = span(node.min[a]);
            let (lo1, hi1) = span(node.max[a]);
            near = max1(near, min1(lo0, lo1));
            far = min1(far, max1(hi0, hi1));
        }
        near > far * BOX_FAR_SCALE
    }
}

/// Most packets traced together as one group.
pub const MAX_GROUP: usize = 64;

/// Closest hits of a group of coherent packets (up to [`MAX_GROUP`]), traversed together: a node is
/// tested against the first packet still in play; only when that packet misses is the whole group
/// culled by [`GroupBounds`] or the next packet tried (Wald, Boulos and Shirley, "Ray Tracing
/// Deformable Scenes Using Dynamic Bounding Volume Hierarchies", ACM TOG 2007). Each lane's result
/// is exactly what [`intersect8`] gives it.
pub fn intersect_group(scene: &CompiledScene, rays: &[Ray8], hits: &mut [Hit8]) {
    assert!(rays.len() <= MAX_GROUP && hits.len() == rays.len());
    for (h, r) in hits.iter_mut().zip(rays) {
        *h = Hit8::miss(r.t_max);
    }
    let n = rays.len();
    if n == 0 {
        return;
    }
    let group = GroupBounds::of(rays);
    let base = scene.triangle_count() as i32;
    let test = |node: &Node, rel: &Option<Relative>, p: usize, hits: &[Hit8]| {
        let (ray, t) = (&rays[p], hits[p].t);
        match rel {
            Some(rel) => entering_relative(rel, ray, t, ray.active),
            None => entering(node, ray, t, ray.active),
        }
    };
    let test_inline = |node: &Node, rel: &Option<Relative>, p: usize, hits: &[Hit8]| {
        let (ray, t) = (&rays[p], hits[p].t);
        let m = match rel {
            Some(rel) => slab8_relative(rel, ray, t),
            None => slab8(node, ray, t),
        };
        bits(m) & ray.active
    };
    let mut objects = [u64::MAX; MAX_GROUP];
    if scene.object_culling {
        object_masks(scene, rays, &mut objects);
    }
    with_stack(scene.bvh_depth, |stack: &mut [u64]| {
        let mut sp = 1;
        stack[0] = entry(0, 0, n - 1);
        while sp > 0 {
            sp -= 1;
            let (node_index, first, last) = unpack(stack[sp]);
            let node = &scene.nodes[node_index];
            let rel = group.origin.map(|o| Relative::new(node, o));
            let Some(InPlay { first, last, lanes, last_lanes }) =
                in_play(&group, node, first, last, |p| test(node, &rel, p, hits))
            else {
                continue;
            };
            match node.kind() {
                NodeKind::Inner { left, axis } => {
                    let right_first = first_negative(&rays[first], lanes, axis);
                    let (near, far) = if right_first { (left + 1, left) } else { (left, left + 1) };
                    stack[sp] = entry(far as usize, first, last);
                    stack[sp + 1] = entry(near as usize, first, last);
                    sp += 2;
                }
                NodeKind::Triangles { first: tri0, count } => {
                    let object = 1u64 << (node.object() & 63);
                    let leaf = Leaf::new(&scene.triangles, tri0 as usize..(tri0 + count) as usize);
                    for p in first..=last {
                        let ray = &rays[p];
                        if objects[p] & object == 0 {
                            continue;
                        }
                        let m = match p {
                            _ if p == first => lanes,
                            _ if p == last => last_lanes,
                            _ => test_inline(node, &rel, p, hits),
                        };
                        if m == 0 {
                            continue;
                        }
                        triangle::intersect8(&leaf, ray, m, |i, h, t, u, v| {
                            accept(&mut hits[p], h, t, I8::splat(i as i32), u, v);
                            m
                        });
                    }
                }
                NodeKind::Spheres { first: s0, count } => {
                    let object = 1u64 << (node.object() & 63);
                    for p in first..=last {
                        let ray = &rays[p];
                        if objects[p] & object == 0 {
                            continue;
                        }
                        let m = match p {
                            _ if p == first => lanes,
                            _ if p == last => last_lanes,
                            _ => test_inline(node, &rel, p, hits),
                        };
                        if m == 0 {
                            continue;
                        }
                        let m = mask_from_bits(m);
                        for i in s0..s0 + count {
                            let s = Sph::load(&scene.spheres, i as usize);
                            let (h, t) = sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                            accept(&mut hits[p], h & m, t, I8::splat(base + i as i32), F8::ZERO, F8::ZERO);
                        }
                    }
                }
            }
        }
    });
}

/// The packets of a group that enter a node: the first and last of them (narrowed from the range
/// in play), with their entering lanes.
struct InPlay {
    first: usize,
    last: usize,
    lanes: u32,
    last_lanes: u32,
}

/// Narrows `first..=last` to the packets that enter `node`, given `test(p)`, the entering lanes
/// of packet `p`: the first one that enters; failing that, one interval test for the whole group
/// before trying the rest one by one; then the last one that enters. `None` if none does.
#[inline(always)]
fn in_play(
    group: &GroupBounds,
    node: &Node,
    mut first: usize,
    mut last: usize,
    test: impl Fn(usize) -> u32,
) -> Option<InPlay> {
    let mut lanes = test(first);
    if lanes == 0 {
        if group.misses(node) {
            return None;
        }
        while lanes == 0 && first < last {
            first += 1;
            lanes = test(first);
        }
        if lanes == 0 {
            return None;
        }
    }
    let mut last_lanes = if last == first { lanes } else { test(last) };
    while last_lanes == 0 {
        last -= 1;
        last_lanes = if last == first { lanes } else { test(last) };
    }
    Some(InPlay { first, last, lanes, last_lanes })
}

/// A group traversal stack entry: the node and the range of packets still in play.
#[inline(always)]
fn entry(node: usize, first: usize, last: usize) -> u64 {
    (node as u64) << 16 | (first as u64) << 8 | last as u64
}

#[inline(always)]
fn unpack(e: u64) -> (usize, usize, usize) {
    ((e >> 16) as usize, ((e >> 8) & 0xff) as usize, (e & 0xff) as usize)
}

/// Occlusion of a group of coherent packets, traversed together as in [`intersect_group`];
/// `blocked[p]` gets the blocked lanes of packet `p`. Packets whose lanes are all blocked drop out.
pub fn occluded_group(scene: &CompiledScene, rays: &[Ray8], blocked: &mut [u32]) {
    assert!(rays.len() <= MAX_GROUP && blocked.len() == rays.len());
    blocked.fill(0);
    let n = rays.len();
    if n == 0 {
        return;
    }
    let group = GroupBounds::of(rays);
    let mut objects = [u64::MAX; MAX_GROUP];
    if scene.object_culling {
        object_masks(scene, rays, &mut objects);
    }
    let test = |node: &Node, p: usize, blocked: &[u32]| {
        let open = rays[p].active & !blocked[p];
        if open == 0 { 0 } else { bits(slab8(node, &rays[p], rays[p].t_max)) & open }
    };
    with_stack(scene.bvh_depth, |stack: &mut [u64]| {
        let mut sp = 1;
        stack[0] = entry(0, 0, n - 1);
        // Packets before `done` have every active lane blocked.
        let mut done = 0;
        while sp > 0 {
            sp -= 1;
            let (node_index, first, last) = unpack(stack[sp]);
            let first = first.max(done);
            if first > last {
                continue;
            }
            let node = &scene.nodes[node_index];
            let Some(InPlay { first, last, lanes, last_lanes }) =
                in_play(&group, node, first, last, |p| test(node, p, blocked))
            else {
                continue;
            };
            match node.kind() {
                NodeKind::Inner { left, axis } => {
                    let right_first = first_negative(&rays[first], lanes, axis);
                    let (near, far) = if right_first { (left + 1, left) } else { (left, left + 1) };
                    stack[sp] = entry(far as usize, first, last);
                    stack[sp + 1] = entry(near as usize, first, last);
                    sp += 2;
                }
                kind => {
                    let object = 1u64 << (node.object() & 63);
                    let prims = LeafPrims::of(scene, kind);
                    for p in first..=last {
                        if objects[p] & object == 0 {
                            continue;
                        }
                        let m = match p {
                            _ if p == first => lanes,
                            _ if p == last => last_lanes,
                            _ => test(node, p, blocked),
                        };
                        if m != 0 {
                            blocked[p] |= occlude_leaf(scene, &prims, &rays[p], m);
                        }
                    }
                    while done < n && rays[done].active & !blocked[done] == 0 {
                        done += 1;
                    }
                    if done == n {
                        return;
                    }
                }
            }
        }
    });
}

/// A leaf's primitives, prepared once for every packet that enters it.
enum LeafPrims<'a> {
    Triangles(Leaf<'a>),
    Spheres(std::ops::Range<usize>),
}

impl<'a> LeafPrims<'a> {
    #[inline(always)]
    fn of(scene: &'a CompiledScene, kind: NodeKind) -> LeafPrims<'a> {
        let range = |first: u32, count: u32| first as usize..(first + count) as usize;
        match kind {
            NodeKind::Triangles { first, count } => {
                LeafPrims::Triangles(Leaf::new(&scene.triangles, range(first, count)))
            }
            NodeKind::Spheres { first, count } => LeafPrims::Spheres(range(first, count)),
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        }
    }
}

/// The lanes of `lanes` that a leaf's primitives block.
#[inline(always)]
fn occlude_leaf(scene: &CompiledScene, prims: &LeafPrims, ray: &Ray8, lanes: u32) -> u32 {
    let mut blocked = 0;
    match prims {
        LeafPrims::Triangles(leaf) => {
            // Lanes already blocked are not tested again.
            triangle::intersect8(leaf, ray, lanes, |_, h, _, _, _| {
                blocked |= bits(h);
                lanes & !blocked
            });
        }
        LeafPrims::Spheres(range) => {
            let m = mask_from_bits(lanes);
            for i in range.clone() {
                let s = Sph::load(&scene.spheres, i);
                let (h, _) = sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                blocked |= bits(h & m);
                if blocked == lanes {
                    break;
                }
            }
        }
    }
    blocked
}

/// For each packet, the objects (bit `i` for object `i`, at most 64) whose bounding sphere some
/// active lane's segment comes near: the point of the ray closest to the centre, clamped to
/// `[t_min, t_max]`, lies within the radius widened by 1e-5 of the distance, which covers the
/// rounding of the test. Leaves of the other objects are skipped.
fn object_masks(scene: &CompiledScene, rays: &[Ray8], masks: &mut [u64]) {
    for (mask, r) in masks.iter_mut().zip(rays) {
        let active = mask_from_bits(r.active);
        let dd = r.dir.dot(r.dir);
        *mask = 0;
        for (i, s) in scene.objects.iter().enumerate() {
            let f = V3x8::splat(s.center.to_array()).sub(r.origin);
            let t = simd::max(r.t_min, simd::min(f.dot(r.dir) / dd, r.t_max));
            let gap = V3x8 { x: t * r.dir.x - f.x, y: t * r.dir.y - f.y, z: t * r.dir.z - f.z };
            let reach = F8::splat(s.radius) * F8::splat(1.0 + 1e-5) + f.dot(f).sqrt() * F8::splat(1e-5);
            if bits(simd::le(gap.dot(gap), reach * reach) & active) != 0 {
                *mask |= 1 << i;
            }
        }
    }
}
