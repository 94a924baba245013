//! Packet traversal of the 4-wide BVH ([`WideNode`]): groups of up to [`MAX_GROUP`] packets of
//! eight rays ([`intersect_group`], [`occluded_group`]) visit a child together when any of their
//! rays enters it (Wald, Slusallek, Benthin and Wagner, "Interactive Rendering with Coherent Ray
//! Tracing", EG 2001), each stack entry carrying the mask of the packets still in play, with
//! cheaper box tests when the group's rays share direction signs or an origin (`Frame`). The
//! children of a wide node are pushed nearest last by the direction of one ray of the group, and
//! each child's box (a lane of its parent's SoA rows) is tested when it is popped, against the
//! hits found so far. The tree is the one single-ray traversal reads ([`super::wide`]), as in
//! Embree's hybrid kernels over BVH8.
//!
//! Every lane computes exactly what the scalar path computes for its ray, so the results agree
//! with [`super::scalar`] bit for bit; only the order of visits differs, and [`super::Hit::beaten_by`]
//! makes the closest hit independent of that order.

use super::instance;
use super::packet::{Hit8, Ray8};
use super::sphere::{self, Sph};
use super::triangle::{self, Leaf, Ray1x8};
use super::wide;
use crate::compile::bvh::WIDTH;
use crate::compile::soa::BLOCK;
use crate::compile::{CompiledScene, NodeKind, WideNode};
use crate::simd::{self, F4, F8, I8, Isa, M8, V3x8, bits, mask_from_bits};
use crate::util::float::BOX_FAR_SCALE;

/// One child's box, read from its lane of the parent's rows.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: [f32; 3],
    max: [f32; 3],
}

impl Bounds {
    #[inline(always)]
    fn of(node: &WideNode, lane: usize) -> Bounds {
        Bounds {
            min: [node.min[0][lane], node.min[1][lane], node.min[2][lane]],
            max: [node.max[0][lane], node.max[1][lane], node.max[2][lane]],
        }
    }
}

/// Lanes entering the box within `[t_min, t_max]`.
#[inline(always)]
fn slab8(node: &Bounds, ray: &Ray8, t_max: F8) -> M8 {
    let o = &ray.origin;
    let inv = &ray.inv_dir;
    let axis = |min: f32, max: f32, o: F8, inv: F8| {
        let t0 = (F8::splat(min) - o) * inv;
        let t1 = (F8::splat(max) - o) * inv;
        simd::slab_axis(t0, t1)
    };
    let (nx, fx) = axis(node.min[0], node.max[0], o.x, inv.x);
    let (ny, fy) = axis(node.min[1], node.max[1], o.y, inv.y);
    let (nz, fz) = axis(node.min[2], node.max[2], o.z, inv.z);
    let near = simd::max(nz, simd::max(ny, simd::max(nx, ray.t_min)));
    let far = simd::min(fz, simd::min(fy, simd::min(fx, t_max)));
    simd::le(near, far * F8::splat(BOX_FAR_SCALE))
}

/// What a group's rays share, for cheaper box tests: the sign of each inverse-direction component
/// (then each axis's entry plane is known) and, for primary rays, the origin.
#[derive(Clone, Copy, Debug)]
struct Frame {
    /// Per axis, whether every active lane's inverse direction is negative; `None` if the signs
    /// differ on some axis.
    negative: Option<[bool; 3]>,
    origin: Option<[f32; 3]>,
}

/// A node's box as [`Frame`] lets a group test it.
enum Planes {
    /// Entry and exit plane of each axis, minus the shared origin.
    Relative { near: [f32; 3], far: [f32; 3] },
    /// Entry and exit plane of each axis.
    Octant { near: [f32; 3], far: [f32; 3] },
    /// Nothing shared: [`slab8`].
    General,
}

impl Frame {
    fn of(rays: &[Ray8]) -> Frame {
        let (mut pos, mut neg) = ([false; 3], [false; 3]);
        for r in rays {
            for (a, inv) in [r.inv_dir.x, r.inv_dir.y, r.inv_dir.z].into_iter().enumerate() {
                // inv_dir is never zero or NaN.
                let negative = bits(simd::lt(inv, F8::ZERO)) & r.active;
                pos[a] |= negative != r.active;
                neg[a] |= negative != 0;
            }
        }
        let shared = (0..3).all(|a| !(pos[a] && neg[a]));
        Frame { negative: shared.then_some(neg), origin: common_origin(rays) }
    }

    /// On an axis where `inv > 0`, `min ≤ max` gives `(min − o)·inv ≤ (max − o)·inv`, since
    /// rounding is monotone: the minimum [`slab8`] takes is the min plane's distance, and the
    /// maximum the max plane's; mirrored where `inv < 0`. So the planes can be chosen once per node.
    /// With a shared origin, `b − o` is the same in every lane and is computed once too.
    #[inline(always)]
    fn planes(&self, node: &Bounds) -> Planes {
        let Some(negative) = self.negative else { return Planes::General };
        let pick = |a: usize, entry: bool| if negative[a] == entry { node.max[a] } else { node.min[a] };
        let near = [pick(0, true), pick(1, true), pick(2, true)];
        let far = [pick(0, false), pick(1, false), pick(2, false)];
        match self.origin {
            Some(o) => Planes::Relative {
                near: [near[0] - o[0], near[1] - o[1], near[2] - o[2]],
                far: [far[0] - o[0], far[1] - o[1], far[2] - o[2]],
            },
            None => Planes::Octant { near, far },
        }
    }
}

/// [`slab8`] given each axis's entry and exit plane (already minus the origin when `relative`).
#[inline(always)]
fn slab8_planes<const RELATIVE: bool>(near: &[f32; 3], far: &[f32; 3], ray: &Ray8, t_max: F8) -> M8 {
    let (o, inv) = (&ray.origin, &ray.inv_dir);
    let t = |plane: f32, o: F8, inv: F8| {
        if RELATIVE { F8::splat(plane) * inv } else { (F8::splat(plane) - o) * inv }
    };
    let t_near = simd::max(
        t(near[2], o.z, inv.z),
        simd::max(t(near[1], o.y, inv.y), simd::max(t(near[0], o.x, inv.x), ray.t_min)),
    );
    let t_far = simd::min(
        t(far[2], o.z, inv.z),
        simd::min(t(far[1], o.y, inv.y), simd::min(t(far[0], o.x, inv.x), t_max)),
    );
    simd::le(t_near, t_far * F8::splat(BOX_FAR_SCALE))
}

/// The packets of `mask` whose lanes of `open(p)` enter the node by `test`; their entering lanes
/// go to `lanes_of`.
#[inline(always)]
fn enter(
    mask: u64,
    rays: &[Ray8],
    lanes_of: &mut [u32; MAX_GROUP],
    open: impl Fn(usize) -> (u32, F8),
    test: impl Fn(&Ray8, F8) -> M8,
) -> u64 {
    let mut entered = 0u64;
    let mut m = mask;
    while m != 0 {
        let p = m.trailing_zeros() as usize;
        m &= m - 1;
        let (lanes, t_max) = open(p);
        let lanes = bits(test(&rays[p], t_max)) & lanes;
        lanes_of[p] = lanes;
        entered |= ((lanes != 0) as u64) << p;
    }
    entered
}

/// [`enter`] with the box test that `planes` allows.
#[inline(always)]
fn enter_node(
    node: &Bounds,
    planes: &Planes,
    mask: u64,
    rays: &[Ray8],
    lanes_of: &mut [u32; MAX_GROUP],
    open: impl Fn(usize) -> (u32, F8),
) -> u64 {
    match planes {
        Planes::Relative { near, far } => {
            enter(mask, rays, lanes_of, open, |r, t| slab8_planes::<true>(near, far, r, t))
        }
        Planes::Octant { near, far } => {
            enter(mask, rays, lanes_of, open, |r, t| slab8_planes::<false>(near, far, r, t))
        }
        Planes::General => enter(mask, rays, lanes_of, open, |r, t| slab8(node, r, t)),
    }
}

/// The origin of every active lane of `rays`, if they share one (a pinhole camera's primary rays).
fn common_origin(rays: &[Ray8]) -> Option<[f32; 3]> {
    let first = rays.iter().find(|r| r.active != 0)?;
    let lane = first.active.trailing_zeros() as usize;
    let o = [first.origin.x, first.origin.y, first.origin.z].map(|c| c.as_array()[lane]);
    let same = rays.iter().all(|r| {
        let eq = simd::eq(r.origin.x, F8::splat(o[0]))
            & simd::eq(r.origin.y, F8::splat(o[1]))
            & simd::eq(r.origin.z, F8::splat(o[2]));
        bits(eq) & r.active == r.active
    });
    same.then_some(o)
}

/// Binds `$stack` to a traversal stack of `$depth` entries of `$t` in the caller's frame: sized
/// tiers, so that shallow trees do not pay for clearing a deep stack, and the heap beyond 256.
/// A macro, unlike [`with_stack`], so that a group traversal's loop stays in the body that
/// `per_isa!` compiles once per ISA: passed to `with_stack` as a closure, the loop was compiled
/// once, as a function of its own for x86-64-v3, and both copies called it, so the AVX-512 copy
/// ran none of its loop with AVX-512. Kept in the body, the x86-64-v3 loop also runs 3.8–6.3% fewer
/// instructions (callgrind, docs/performance-log.md).
macro_rules! stack_in_frame {
    ($stack:ident: [$t:ty; $depth:expr]) => {
        let (mut tier32, mut tier64, mut tier256, mut heap): ([$t; 32], [$t; 64], [$t; 256], Vec<$t>);
        let $stack: &mut [$t] = match $depth + 2 {
            0..=32 => {
                tier32 = [<$t>::default(); 32];
                &mut tier32
            }
            33..=64 => {
                tier64 = [<$t>::default(); 64];
                &mut tier64
            }
            65..=256 => {
                tier256 = [<$t>::default(); 256];
                &mut tier256
            }
            n => {
                heap = vec![<$t>::default(); n];
                &mut heap
            }
        };
    };
}

/// Runs `f` with a traversal stack of `depth` entries ([`stack_in_frame!`]'s tiers).
#[inline(always)]
pub(crate) fn with_stack<T: Copy + Default, R>(depth: usize, f: impl FnOnce(&mut [T]) -> R) -> R {
    stack_in_frame!(stack: [T; depth]);
    f(stack)
}

/// Pushes the children of wide node `index` for the packets of `mask`, farthest first by the
/// direction of the first active lane of the first packet: along that direction, the child whose
/// box centre projects further is popped later. With `prefetch` ([`prefetches`]), what each
/// child holds is prefetched: an inner child's node (two cache lines), a triangle leaf's blocks
/// (five lines each). The group tests the child's box for each of its packets before it reads
/// either, which is time for the lines to arrive.
#[inline(always)]
fn push_children(
    scene: &CompiledScene,
    index: u32,
    mask: u64,
    rays: &[Ray8],
    stack: &mut [(u64, u32, u8)],
    sp: &mut usize,
    prefetch: bool,
) {
    let wide = &scene.wide;
    let node = &wide[index as usize];
    let mut valid = node.valid();
    let r = &rays[mask.trailing_zeros() as usize];
    let lane = r.active.trailing_zeros() as usize;
    let d = [r.dir.x, r.dir.y, r.dir.z].map(|c| F4::splat(c.as_array()[lane]));
    let centre = |a: usize| F4::new(node.min[a]) + F4::new(node.max[a]);
    let key = (centre(0) * d[0] + centre(1) * d[1] + centre(2) * d[2]).to_array();
    // Insertion sort of the valid lanes by decreasing key.
    let mut order = [0u8; WIDTH];
    let mut n = 0;
    while valid != 0 {
        let c = valid.trailing_zeros() as usize;
        valid &= valid - 1;
        let mut i = n;
        while i > 0 && key[order[i - 1] as usize] < key[c] {
            order[i] = order[i - 1];
            i -= 1;
        }
        order[i] = c as u8;
        n += 1;
    }
    for &c in &order[..n] {
        stack[*sp] = (mask, index, c);
        *sp += 1;
        if prefetch {
            prefetch_child(scene, node.kind(c as usize));
        }
    }
}

/// Prefetches what a child holds: an inner child's node (two cache lines), the blocks of a
/// triangle leaf (five lines each; two blocks where the leaf runs on into the next one).
#[inline(always)]
pub(crate) fn prefetch_child(scene: &CompiledScene, kind: NodeKind) {
    match kind {
        NodeKind::Inner { left, .. } => {
            let child = &scene.wide[left as usize];
            simd::prefetch(&child.min);
            simd::prefetch(&child.child);
        }
        NodeKind::Triangles { first, count } => {
            let blocks = scene.triangles.blocks();
            let fetch = |b: usize| {
                for row in blocks.get(b).iter().flat_map(|block| block.rows.iter().step_by(2)) {
                    simd::prefetch(row);
                }
            };
            let (b0, b1) = (first as usize / BLOCK, (first + count.max(1) - 1) as usize / BLOCK);
            fetch(b0);
            // Half the leaves run on into the next block (docs/performance-log.md, "Issue #12,
            // fourth pass"); its lines are prefetched too.
            if b1 != b0 {
                fetch(b1);
            }
        }
        _ => {}
    }
}

/// Whether the group traversals prefetch what each child they push holds (`push_children`), and
/// the unpacked packing walks rays in turn: when the nodes and triangles the traversal reads
/// ([`CompiledScene::trace_bytes`]) are at least [`PREFETCH_FROM_BYTES`].
#[inline(always)]
pub fn prefetches(scene: &CompiledScene) -> bool {
    scene.trace_bytes() >= PREFETCH_FROM_BYTES
}

/// Trace data from which the group traversals prefetch children. `rt bench` on one thread,
/// alternated with and without: 10^5-triangle scenes (6.5 MB: scene7, `--mesh 100000`) ran 0–12%
/// slower with the prefetches, a 3·10^5 mesh (20 MB) 1–22% faster, million-triangle scenes
/// (65 MB) up to 23% faster on primary rays (docs/performance-log.md, "Prefetched children").
pub const PREFETCH_FROM_BYTES: usize = 16 << 20;

/// Lanes at or below which a lone packet leaves the closest-hit group traversal and finishes its
/// lanes one by one through the same tree ([`super::wide`]): the hybrid of Benthin, Wald, Woop, Ernst and
/// Mark, "Combining Single and Packet-Ray Tracing for Arbitrary Ray Distributions on the Intel
/// MIC Architecture", TVCG 2012 (Embree's `BVHNIntersectorKHybrid`). Callgrind, scene7's
/// reflection rays: 5.2% fewer instructions at 2 lanes, the same at 4; primary rays unchanged;
/// occlusion rays ran 0.6% more instructions with it and do not switch.
pub const HYBRID_LANES: u32 = 2;

/// Entering lanes at or below which a packet tests a triangle leaf one ray at a time, each ray
/// against up to eight triangles in one test (`wide::intersect_triangles`), instead of
/// triangle by triangle for all eight lanes. Callgrind, reflection rays in groups: copies-beast
/// 249.4 → 230.4 M instructions (−7.6%), scene7 122.1 → 114.2 M (−6.5%), bumpy-1m 305.2 → 296.2
/// M (−3.0%); shadow rays 0.9–2.8% fewer. At 2 lanes copies-beast ran the same and the others
/// more (docs/performance-log.md).
pub const LEAF_LANES_ALONE: u32 = 1;

/// Whether the one packet of `entered` has at most [`HYBRID_LANES`] lanes in `lanes_of`.
#[inline(always)]
fn few(lanes_of: &[u32; MAX_GROUP], entered: u64) -> bool {
    lanes_of[entered.trailing_zeros() as usize].count_ones() <= HYBRID_LANES
}

/// Stack entries a group traversal of the scene's wide tree needs: each level pops one entry and
/// pushes at most [`WIDTH`].
#[inline(always)]
fn stack_depth(scene: &CompiledScene) -> usize {
    (WIDTH - 1) * scene.wide_depth + 1
}

/// Most packets traced together as one group.
pub const MAX_GROUP: usize = 64;

/// Closest hits of eight rays: [`intersect_group`] with a group of one.
pub fn intersect8(scene: &CompiledScene, ray: &Ray8) -> Hit8 {
    let mut hit = [Hit8::miss(ray.t_max)];
    intersect_group(scene, std::slice::from_ref(ray), &mut hit);
    hit[0]
}

/// Which of eight rays are blocked within their `(t_min, t_max)`: bit `i` for lane `i`
/// ([`occluded_group`] with a group of one).
pub fn occluded8(scene: &CompiledScene, ray: &Ray8) -> u32 {
    let mut blocked = [0];
    occluded_group(scene, std::slice::from_ref(ray), &mut blocked);
    blocked[0]
}

/// [`super::culling_pad`] of each lane of `ray`, by the same expression.
#[inline(always)]
fn culling_pad8(scene: &CompiledScene, ray: &Ray8) -> F8 {
    let root = &scene.nodes[0];
    let o = [ray.origin.x, ray.origin.y, ray.origin.z];
    let reach =
        |a: usize| simd::max((F8::splat(root.min[a]) - o[a]).abs(), (F8::splat(root.max[a]) - o[a]).abs());
    let r = simd::max(simd::max(reach(0), reach(1)), reach(2));
    let d = simd::max(simd::max(ray.dir.x.abs(), ray.dir.y.abs()), ray.dir.z.abs());
    F8::splat(super::PAD_SCALE) * r / d
}

/// Keeps the candidates that beat the current hits: smaller `t`, or equal `t` and first by the
/// tie rule ([`CompiledScene::wins_tie`], lane by lane: ties are rare); `t_far` is their far end
/// ([`super::Closest::t_far`]), which replaces `far` where they are kept.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn accept(
    scene: &CompiledScene,
    hit: &mut Hit8,
    far: &mut F8,
    candidate: M8,
    t: F8,
    t_far: F8,
    prim: I8,
    u: F8,
    v: F8,
) {
    // One mask test for the common case, every candidate behind its lane's hit.
    let near = candidate & simd::le(t, hit.t);
    let near_bits = bits(near);
    if near_bits == 0 {
        return;
    }
    let mut take = near & simd::lt(t, hit.t);
    let tie = near_bits & !bits(take);
    if tie != 0 {
        take |= ties_won(scene, tie, prim, hit.prim);
    }
    hit.t = simd::select(take, t, hit.t);
    hit.prim = simd::select_i(take, prim, hit.prim);
    hit.u = simd::select(take, u, hit.u);
    hit.v = simd::select(take, v, hit.v);
    *far = simd::select(take, t_far, *far);
}

/// The lanes of `tie` where `prim` wins the tie against `current` ([`CompiledScene::wins_tie`]).
#[cold]
#[inline(never)]
fn ties_won(scene: &CompiledScene, mut tie: u32, prim: I8, current: I8) -> M8 {
    let (prim, current) = (prim.to_array(), current.to_array());
    let mut won = 0;
    while tie != 0 {
        let l = tie.trailing_zeros() as usize;
        tie &= tie - 1;
        if scene.wins_tie(prim[l] as u32, current[l] as u32) {
            won |= 1 << l;
        }
    }
    mask_from_bits(won)
}

/// Closest hits of a group of packets (up to [`MAX_GROUP`]) traversed together: each stack entry
/// carries the mask of the packets that entered its parent, every one of them is tested against
/// the child's box, and only those that enter it go on. Each lane's result is exactly what the
/// scalar oracle gives its ray.
pub fn intersect_group(scene: &CompiledScene, rays: &[Ray8], hits: &mut [Hit8]) {
    intersect_group_on(Isa::best(), scene, rays, hits)
}

crate::per_isa! {
    /// [`intersect_group`] compiled for `isa`.
    pub fn intersect_group_on(scene: &CompiledScene, rays: &[Ray8], hits: &mut [Hit8]) => intersect_group_body
}

#[inline(always)]
fn intersect_group_body(scene: &CompiledScene, rays: &[Ray8], hits: &mut [Hit8]) {
    assert!(rays.len() <= MAX_GROUP && hits.len() == rays.len());
    let mut all = 0u64;
    // Each packet's far ends and pads (`super::Closest`), beside its hits rather than in them,
    // so that `hits` stays a power-of-two stride.
    let mut far = [F8::ZERO; MAX_GROUP];
    let mut pad = [F8::ZERO; MAX_GROUP];
    for (p, (h, r)) in hits.iter_mut().zip(rays).enumerate() {
        *h = Hit8::miss(r.t_max);
        pad[p] = culling_pad8(scene, r);
        far[p] = r.t_max + pad[p];
        if r.active != 0 {
            all |= 1 << p;
        }
    }
    if all == 0 {
        return;
    }
    let base = scene.triangle_count() as i32;
    let mut objects = [u64::MAX; MAX_GROUP];
    if scene.object_culling {
        object_masks(scene, rays, &mut objects);
    }
    let mut lanes_of = [0u32; MAX_GROUP];
    let frame = Frame::of(rays);
    let wide = &scene.wide;
    stack_in_frame!(stack: [(u64, u32, u8); stack_depth(scene)]);
    let mut sp = 0;
    let prefetch = prefetches(scene);
    // The stack of the lanes that go on alone, made for the first of them.
    let mut lone_stack = Vec::new();
    push_children(scene, 0, all, rays, stack, &mut sp, prefetch);
    while sp > 0 {
        sp -= 1;
        let (mask, parent, lane) = stack[sp];
        let node = &wide[parent as usize];
        let lane = lane as usize;
        let bounds = Bounds::of(node, lane);
        let planes = frame.planes(&bounds);
        let entered = enter_node(&bounds, &planes, mask, rays, &mut lanes_of, |p| (rays[p].active, far[p]));
        if entered == 0 {
            continue;
        }
        match node.kind(lane) {
            NodeKind::Inner { left, .. } if entered & (entered - 1) == 0 && few(&lanes_of, entered) => {
                // One packet with few lanes left: each finishes the subtree alone.
                let p = entered.trailing_zeros() as usize;
                let mut m = lanes_of[p];
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    if lone_stack.is_empty() {
                        lone_stack.resize(wide::walk_stack(scene), (0, 0, 0.0));
                    }
                    let closest = wide::intersect_from(
                        scene,
                        left,
                        &rays[p].lane(l),
                        hits[p].closest(&far[p], &pad[p], l),
                        &mut lone_stack,
                    );
                    hits[p].set_closest(&mut far[p], l, closest);
                }
            }
            NodeKind::Inner { left, .. } => {
                push_children(scene, left, entered, rays, stack, &mut sp, prefetch)
            }
            NodeKind::Triangles { first: tri0, count } => {
                let leaf = Leaf::new(&scene.triangles, tri0 as usize..(tri0 + count) as usize);
                let mut m = entered & in_object(scene, &objects, node.object(lane));
                while m != 0 {
                    let p = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let lanes = lanes_of[p];
                    if lanes.count_ones() <= LEAF_LANES_ALONE {
                        let mut m = lanes;
                        while m != 0 {
                            let l = m.trailing_zeros() as usize;
                            m &= m - 1;
                            let ray = Ray1x8::from_lane(scene.triangles.mode, &rays[p], l);
                            let mut closest = hits[p].closest(&far[p], &pad[p], l);
                            wide::intersect_triangles(scene, tri0, count, &ray, &mut closest);
                            hits[p].set_closest(&mut far[p], l, closest);
                        }
                        continue;
                    }
                    triangle::intersect8(
                        &leaf,
                        &rays[p],
                        lanes,
                        #[inline(always)]
                        |i, h, t, u, v, t_far| {
                            accept(
                                scene,
                                &mut hits[p],
                                &mut far[p],
                                h,
                                t,
                                t_far + pad[p],
                                I8::splat(i as i32),
                                u,
                                v,
                            );
                            lanes
                        },
                    );
                }
            }
            NodeKind::Instance { index } => {
                // Lane by lane through the instance's own tree (the scalar path).
                let mut m = entered;
                while m != 0 {
                    let p = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let mut lanes = lanes_of[p];
                    while lanes != 0 {
                        let l = lanes.trailing_zeros() as usize;
                        lanes &= lanes - 1;
                        let mut closest = hits[p].closest(&far[p], &pad[p], l);
                        instance::intersect_wide(scene, index, &rays[p].lane(l), &mut closest);
                        hits[p].set_closest(&mut far[p], l, closest);
                    }
                }
            }
            NodeKind::Spheres { first: s0, count } => {
                let mut m = entered & in_object(scene, &objects, node.object(lane));
                while m != 0 {
                    let p = m.trailing_zeros() as usize;
                    m &= m - 1;
                    let (ray, lm) = (&rays[p], mask_from_bits(lanes_of[p]));
                    for i in s0..s0 + count {
                        let s = Sph::load(&scene.spheres, i as usize);
                        let (h, t) = sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                        accept(
                            scene,
                            &mut hits[p],
                            &mut far[p],
                            h & lm,
                            t,
                            t + pad[p],
                            I8::splat(base + i as i32),
                            F8::ZERO,
                            F8::ZERO,
                        );
                    }
                }
            }
        }
    }
}

/// The packets (as a mask) whose segments come near `object`, the object of a leaf
/// ([`object_masks`]): every packet when object culling is off.
#[inline(always)]
fn in_object(scene: &CompiledScene, objects: &[u64; MAX_GROUP], object: u32) -> u64 {
    if !scene.object_culling {
        return u64::MAX;
    }
    let object = 1u64 << (object & 63);
    objects.iter().enumerate().fold(0, |m, (p, &o)| m | (((o & object != 0) as u64) << p))
}

/// Occlusion of a group of packets traversed together as in [`intersect_group`]; packets whose
/// lanes are all blocked drop out of every mask, and the traversal ends when none is left.
pub fn occluded_group(scene: &CompiledScene, rays: &[Ray8], blocked: &mut [u32]) {
    occluded_group_on(Isa::best(), scene, rays, blocked)
}

crate::per_isa! {
    /// [`occluded_group`] compiled for `isa`.
    pub fn occluded_group_on(scene: &CompiledScene, rays: &[Ray8], blocked: &mut [u32]) => occluded_group_body
}

#[inline(always)]
fn occluded_group_body(scene: &CompiledScene, rays: &[Ray8], blocked: &mut [u32]) {
    assert!(rays.len() <= MAX_GROUP && blocked.len() == rays.len());
    blocked.fill(0);
    let mut live = 0u64;
    for (p, r) in rays.iter().enumerate() {
        if r.active != 0 {
            live |= 1 << p;
        }
    }
    if live == 0 {
        return;
    }
    let mut objects = [u64::MAX; MAX_GROUP];
    if scene.object_culling {
        object_masks(scene, rays, &mut objects);
    }
    let mut lanes_of = [0u32; MAX_GROUP];
    let frame = Frame::of(rays);
    let wide = &scene.wide;
    stack_in_frame!(stack: [(u64, u32, u8); stack_depth(scene)]);
    let mut sp = 0;
    let prefetch = prefetches(scene);
    push_children(scene, 0, live, rays, stack, &mut sp, prefetch);
    while sp > 0 {
        sp -= 1;
        let (mask, parent, lane) = stack[sp];
        let mask = mask & live;
        if mask == 0 {
            continue;
        }
        let node = &wide[parent as usize];
        let lane = lane as usize;
        let bounds = Bounds::of(node, lane);
        let planes = frame.planes(&bounds);
        let open = |p: usize| (rays[p].active & !blocked[p], rays[p].t_max);
        let entered = enter_node(&bounds, &planes, mask, rays, &mut lanes_of, open);
        if entered == 0 {
            continue;
        }
        match node.kind(lane) {
            NodeKind::Inner { left, .. } => {
                push_children(scene, left, entered, rays, stack, &mut sp, prefetch)
            }
            kind => {
                let prims = LeafPrims::of(scene, kind);
                let mut m = entered & in_object(scene, &objects, node.object(lane));
                while m != 0 {
                    let p = m.trailing_zeros() as usize;
                    m &= m - 1;
                    blocked[p] |= occlude_leaf(scene, &prims, &rays[p], lanes_of[p]);
                    if blocked[p] == rays[p].active {
                        live &= !(1 << p);
                    }
                }
                if live == 0 {
                    return;
                }
            }
        }
    }
}

/// A leaf's primitives, prepared once for every packet that enters it.
enum LeafPrims<'a> {
    Triangles(Leaf<'a>),
    Spheres(std::ops::Range<usize>),
    Instance(u32),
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
            NodeKind::Instance { index } => LeafPrims::Instance(index),
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        }
    }
}

/// The lanes of `lanes` that a leaf's primitives block.
#[inline(always)]
fn occlude_leaf(scene: &CompiledScene, prims: &LeafPrims, ray: &Ray8, lanes: u32) -> u32 {
    let mut blocked = 0;
    match prims {
        LeafPrims::Triangles(leaf) if lanes.count_ones() <= LEAF_LANES_ALONE => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                let one = Ray1x8::from_lane(scene.triangles.mode, ray, l);
                if wide::occluded_triangles(scene, leaf.first as u32, leaf.len() as u32, &one) {
                    blocked |= 1 << l;
                }
            }
        }
        LeafPrims::Triangles(leaf) => {
            // Lanes already blocked are not tested again.
            triangle::intersect8(
                leaf,
                ray,
                lanes,
                #[inline(always)]
                |_, h, _, _, _, _| {
                    blocked |= bits(h);
                    lanes & !blocked
                },
            );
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
        LeafPrims::Instance(index) => {
            let mut m = lanes;
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                if instance::occluded_wide(scene, *index, &ray.lane(l)) {
                    blocked |= 1 << l;
                }
            }
        }
    }
    blocked
}

/// For each packet, the objects (bit `i` for object `i`, at most 64) whose bounding sphere some
/// active lane's segment comes near: the point of the ray closest to the centre, clamped to
/// `[t_min, t_max]`, does not lie beyond the radius widened by 1e-5 of the distance, which
/// covers the rounding of the test. Leaves of the other objects are skipped. A lane whose test
/// overflows (a sphere near `f32::MAX`: ∞ − ∞ or ∞·0 give NaN) keeps the object: only a lane
/// that is provably outside culls.
fn object_masks(scene: &CompiledScene, rays: &[Ray8], masks: &mut [u64]) {
    for (mask, r) in masks.iter_mut().zip(rays) {
        let dd = r.dir.dot(r.dir);
        *mask = 0;
        for (i, s) in scene.objects.iter().enumerate() {
            let f = V3x8::splat(s.center.to_array()).sub(r.origin);
            let t = simd::max(r.t_min, simd::min(f.dot(r.dir) / dd, r.t_max));
            let gap = V3x8 { x: t * r.dir.x - f.x, y: t * r.dir.y - f.y, z: t * r.dir.z - f.z };
            let reach = F8::splat(s.radius) * F8::splat(1.0 + 1e-5) + f.dot(f).sqrt() * F8::splat(1e-5);
            let outside = bits(simd::gt(gap.dot(gap), reach * reach));
            if r.active & !outside != 0 {
                *mask |= 1 << i;
            }
        }
    }
}
