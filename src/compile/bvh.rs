//! The BVH: built by obvhs (PLOC, Meister and Bittner, TVCG 2018, with reinsertion and leaf
//! collapse), then flattened into our own traversal layout.
//!
//! Our layout is a binary tree of 32-byte nodes, children stored as adjacent pairs, leaves holding
//! either triangles or spheres (a mixed obvhs leaf is split into one of each), and each inner node
//! carrying the axis along which its children are ordered, so traversal can visit the near child
//! first from the sign of one direction component.

use glam::Vec3;
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use std::collections::VecDeque;

/// A BVH node: bounds and either two children or one primitive range.
///
/// Invariants: for an inner node, the children are `nodes[first]` and `nodes[first + 1]`, and
/// their centroids are ordered along `axis()` (left not greater). For a leaf, `first..first + count`
/// indexes the triangle or sphere arrays of the compiled scene, and all its primitives belong to
/// one object (a leaf of obvhs's tree that mixes kinds or objects is split into a small subtree).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Node {
    pub min: [f32; 3],
    pub first: u32,
    pub max: [f32; 3],
    /// Bits 30–31: kind (0 inner, 1 triangle leaf, 2 sphere leaf, 3 instance leaf); bits 0–29:
    /// axis or count (an instance leaf holds one instance, count 1).
    pub packed: u32,
}

const _: () = assert!(size_of::<Node>() == 32);

const KIND_SHIFT: u32 = 30;
const INNER: u32 = 0;
const TRIANGLES: u32 = 1;
const SPHERES: u32 = 2;
/// A leaf that names one instance of a shared mesh ([`super::instance`]); count 1, so that its
/// packed bits never equal [`EMPTY_LANE`].
const INSTANCE: u32 = 3;
const LOW_BITS: u32 = (1 << KIND_SHIFT) - 1;
/// Leaves: bits 0–7 count the primitives, bits 8–29 name their object.
const COUNT_BITS: u32 = 8;
const COUNT_MASK: u32 = (1 << COUNT_BITS) - 1;
/// The object index of leaves whose object does not fit in 22 bits: never culled.
pub const NO_OBJECT: u32 = LOW_BITS >> COUNT_BITS;

/// What a node holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    Inner {
        left: u32,
        axis: u32,
    },
    Triangles {
        first: u32,
        count: u32,
    },
    Spheres {
        first: u32,
        count: u32,
    },
    /// Instance `index` of [`super::instance::Instances::list`].
    Instance {
        index: u32,
    },
}

impl Node {
    /// The node's box.
    pub fn bounds(&self) -> Aabb {
        Aabb::new(Vec3::from(self.min).into(), Vec3::from(self.max).into())
    }

    #[inline(always)]
    pub fn kind(&self) -> NodeKind {
        let low = self.packed & LOW_BITS;
        match self.packed >> KIND_SHIFT {
            INNER => NodeKind::Inner { left: self.first, axis: low },
            TRIANGLES => NodeKind::Triangles { first: self.first, count: low & COUNT_MASK },
            SPHERES => NodeKind::Spheres { first: self.first, count: low & COUNT_MASK },
            _ => NodeKind::Instance { index: self.first },
        }
    }

    /// Makes this leaf a leaf of instance `index` (its box kept).
    pub(crate) fn set_instance(&mut self, index: u32) {
        debug_assert!(self.is_leaf());
        self.first = index;
        self.packed = (INSTANCE << KIND_SHIFT) | (self.packed & (LOW_BITS & !COUNT_MASK)) | 1;
    }

    /// Moves the primitive range of a triangle or sphere leaf to start at `first`.
    pub(crate) fn set_first(&mut self, first: u32) {
        debug_assert!(self.is_leaf());
        self.first = first;
    }

    /// The object every primitive of this leaf belongs to, or [`NO_OBJECT`] when its index does
    /// not fit the node (or for inner nodes).
    #[inline(always)]
    pub fn object(&self) -> u32 {
        if self.is_leaf() { (self.packed & LOW_BITS) >> COUNT_BITS } else { NO_OBJECT }
    }

    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.packed >> KIND_SHIFT != INNER
    }

    fn new(aabb: &Aabb, first: u32, kind: u32, low: u32) -> Node {
        Node { min: aabb.min.into(), first, max: aabb.max.into(), packed: (kind << KIND_SHIFT) | low }
    }
}

/// The obvhs build presets, from fastest build to best tree, and `Auto`, which picks one of them
/// from the work the tree will serve ([`BvhQuality::for_work`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BvhQuality {
    /// The preset [`BvhQuality::for_work`] picks for the rays the render will trace per
    /// primitive; [`super::compile`] resolves it before the build.
    #[default]
    Auto,
    Fastest,
    VeryFast,
    Fast,
    Medium,
    Slow,
    VerySlow,
}

/// The ray bound per primitive from which [`BvhQuality::for_work`] picks each preset, cheapest
/// first: a better tree pays for its longer build once enough rays go through it. Measured on two
/// million-triangle scenes of different shape (docs/performance-log.md, "The build preset against
/// the work"): `fastest` traces 25–30 % slower than `very-fast` for the same build, `fast` gains
/// up to 4 % over `very-fast` for 10–20 % more build, `medium` and the slow presets gained
/// nothing measurable over `fast` there for 1.3–10× its build, so they are never picked below
/// many rays per primitive (slow and very slow never).
pub const AUTO_THRESHOLDS: [(f64, BvhQuality); 3] =
    [(0.0, BvhQuality::VeryFast), (AUTO_FAST_FROM, BvhQuality::Fast), (AUTO_MEDIUM_FROM, BvhQuality::Medium)];

/// Rays per primitive from which `Auto` builds with [`BvhQuality::Fast`].
pub const AUTO_FAST_FROM: f64 = 16.0;
/// Rays per primitive from which `Auto` builds with [`BvhQuality::Medium`].
pub const AUTO_MEDIUM_FROM: f64 = 512.0;

impl BvhQuality {
    /// The preset for a render that traces `rays` rays (an upper bound known before the build,
    /// [`super::expected_rays`]) through `primitives` primitives: build time grows with the
    /// primitives, the time a better tree saves with the rays, so the choice follows their ratio
    /// ([`AUTO_THRESHOLDS`]). Scenes of fewer than 4096 primitives build in a few milliseconds
    /// whatever the preset and always get [`BvhQuality::Medium`].
    pub fn for_work(rays: u64, primitives: usize) -> BvhQuality {
        if primitives < 4096 {
            return BvhQuality::Medium;
        }
        let per_primitive = rays as f64 / primitives as f64;
        AUTO_THRESHOLDS
            .iter()
            .rev()
            .find(|(from, _)| per_primitive >= *from)
            .map_or(BvhQuality::VeryFast, |t| t.1)
    }

    /// `self`, or for `Auto` the preset [`BvhQuality::for_work`] picks.
    pub fn resolve(self, rays: u64, primitives: usize) -> BvhQuality {
        match self {
            BvhQuality::Auto => BvhQuality::for_work(rays, primitives),
            preset => preset,
        }
    }

    /// The obvhs parameters of a preset; `Auto` unresolved builds as `Medium`.
    pub fn params(self) -> BvhBuildParams {
        match self {
            BvhQuality::Fastest => BvhBuildParams::fastest_build(),
            BvhQuality::VeryFast => BvhBuildParams::very_fast_build(),
            BvhQuality::Fast => BvhBuildParams::fast_build(),
            BvhQuality::Auto | BvhQuality::Medium => BvhBuildParams::medium_build(),
            BvhQuality::Slow => BvhBuildParams::slow_build(),
            BvhQuality::VerySlow => BvhBuildParams::very_slow_build(),
        }
    }
}

/// The flattened tree and the leaf order of the primitives it was built over.
pub struct Flattened {
    pub nodes: Vec<Node>,
    /// Input index (into the triangle list given to [`build`]) of each triangle, in leaf order.
    pub triangle_order: Vec<u32>,
    /// Input index of each sphere, in leaf order.
    pub sphere_order: Vec<u32>,
    /// Levels of `nodes` (a root that is a leaf: 1), counted as the tree is laid out, which
    /// bounds every traversal stack of it.
    pub depth: usize,
}

/// Builds a BVH over `count` primitives, `n_tri` triangles followed by spheres, primitive `i`
/// bounded by `bound(i)`. `objects` gives the object of each primitive in the same order, or is
/// empty when leaves need not be split by object. Pre-splitting is not used: every primitive is
/// in exactly one leaf. The build runs on `threads` threads (0: one per core).
///
/// A scene of many primitives is built in parts (`part_count`): binned-SAH splits of the
/// primitives' centroids cut it into groups (`partition`; their sizes follow the splits:
/// scene7's four hold 16.6k to 34.7k triangles), obvhs builds each group single-handed, the
/// largest left next on whichever worker is free (`largest_first`), each is flattened on its thread,
/// and `join` puts the parts under the tree of the splits. obvhs's PLOC is mostly serial
/// (its merge pass is), so this is what makes the build scale with the threads; its top levels
/// are SAH splits instead of PLOC's clusters (docs/performance-log.md compares the trees). The
/// parts depend on the primitive count only, never on `threads`: the same tree on any number
/// of threads.
pub fn build(
    count: usize,
    bound: &(dyn Fn(usize) -> Aabb + Sync),
    n_tri: usize,
    objects: &[u32],
    quality: BvhQuality,
    threads: usize,
) -> Flattened {
    build_in_parts(count, bound, n_tri, objects, quality, threads, part_count(count))
}

/// [`build`] in `parts` parts (at most).
fn build_in_parts(
    count: usize,
    bound: &(dyn Fn(usize) -> Aabb + Sync),
    n_tri: usize,
    objects: &[u32],
    quality: BvhQuality,
    threads: usize,
    parts: usize,
) -> Flattened {
    use rayon::prelude::*;
    assert!(objects.is_empty() || objects.len() == count, "one object per primitive, or none");
    if count == 0 {
        let empty = Aabb::INVALID;
        return Flattened {
            nodes: vec![Node::new(&empty, 0, TRIANGLES, 0)],
            triangle_order: Vec::new(),
            sphere_order: Vec::new(),
            depth: 1,
        };
    }
    let mut params = quality.params();
    params.pre_split = false;
    if count >= LARGE_COLLAPSE_FROM {
        params.collapse_traversal_cost = LARGE_COLLAPSE_COST;
    }
    // obvhs builds on the rayon pool it runs in: one of `threads` workers for this build.
    let pool = pool(threads);
    install(pool.as_ref(), || {
        let bounds: Vec<Aabb> = (0..count).into_par_iter().map(bound).collect();
        let (parts, top) = partition(&bounds, parts);
        let flats: Vec<Flattened> = largest_first(&parts, Vec::len, |prims| {
            let part_bounds: Vec<Aabb> = prims.iter().map(|&p| bounds[p as usize]).collect();
            // Large groups of primitives with one centroid are built over as one box each
            // (no split parts them: a part holds a whole group).
            let mut units = Units::coincident(&part_bounds);
            let boxes = match units.as_mut() {
                Some(units) => std::mem::take(&mut units.bounds),
                None => part_bounds,
            };
            let bvh2 = build_bvh2(boxes, params);
            flatten(&bvh2, units.as_ref(), prims, &bounds, objects, n_tri)
        });
        join(flats, &top)
    })
}

/// The cost of visiting a node, in triangle tests, that obvhs's leaf collapse weighs against
/// the tests a larger leaf adds, for builds of [`LARGE_COLLAPSE_FROM`] primitives or more
/// (obvhs's presets of leaves up to 8 say 3, which smaller builds keep). A tree that size is
/// more than the caches hold (60–66 bytes of trace data per triangle), so a node visit is mostly
/// waiting for memory, and larger leaves over fewer nodes pay: at `medium`, six alternated
/// rounds, the primary, shadow and reflection rays of copies-beast and bumpy-1m (10^6
/// triangles) traced 3.8–5.9% faster at 6 (medians, 5 or 6 rounds won of 6), and four placings
/// of the 124k-triangle scan flattened (496k) +7.1% / +3.7% on primary / reflection rays (4 of
/// 4 rounds; shadow rays −11.6%, winning 2 of 4). On smaller scenes 6 lost: the two scans alone
/// (65k, 124k) −5% to −13% on primary and reflection rays, chess (75k) −3.5% to −10%, scene5's
/// 1000 spheres −18.5% on primary rays; scene7 (100k) was mixed, −0.8% primary, +4–5% shadow and
/// reflection (docs/performance-log.md). At 10 the trees were nearly the same as at 6.
pub const LARGE_COLLAPSE_COST: f32 = 6.0;

/// Primitives from which a build collapses its leaves at [`LARGE_COLLAPSE_COST`]: about 16 MiB
/// of trace data, where the traversal starts prefetching (`trace::traverse::PREFETCH_FROM_BYTES`).
pub const LARGE_COLLAPSE_FROM: usize = 1 << 18;

/// `f` of every item, on the workers of the current rayon pool, each worker taking the largest
/// item left (by `size`); the results in the items' order. The parts of a build differ in size
/// (scene7's four: 16.6k to 34.7k triangles), and rayon's halving gave one worker the largest
/// two: 14.2 against 10.6 ms of building on two threads.
fn largest_first<T: Sync, R: Send>(
    items: &[T],
    size: impl Fn(&T) -> usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(size(&items[i])));
    let next = AtomicUsize::new(0);
    let workers = rayon::current_num_threads().min(items.len());
    let mut done: Vec<(usize, R)> = (0..workers)
        .into_par_iter()
        .flat_map_iter(|_| {
            let mut mine = Vec::new();
            while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                mine.push((i, f(&items[i])));
            }
            mine
        })
        .collect();
    done.sort_by_key(|&(i, _)| i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// How many parts [`build`] splits `count` primitives into: the largest power of two with at
/// least [`PART_SIZE`] primitives per part, at most [`MAX_PARTS`] (scene7's 10^5 triangles: 4;
/// 10^6: 8). Enough parts for two threads to share them evenly, few enough that their
/// boundaries cost little in the tree.
fn part_count(count: usize) -> usize {
    let k = (count / PART_SIZE).max(1);
    (1 << k.ilog2()).min(MAX_PARTS)
}

/// Fewest primitives per part of a partitioned build (see `part_count`).
pub const PART_SIZE: usize = 1 << 14;
/// Most parts of a partitioned build.
pub const MAX_PARTS: usize = 8;

/// The top of a partitioned build: the binned-SAH splits down to the parts.
enum Top {
    Part(usize),
    Pair(Plane, Box<Top>, Box<Top>),
}

/// One split of [`Top`]: a primitive goes left when its centroid falls in a bin below `split`.
struct Plane {
    axis: usize,
    /// Lower end of the binned range (centroids doubled: `min + max` of a box).
    lo: f32,
    /// Bins per unit of doubled centroid.
    scale: f32,
    split: usize,
}

impl Plane {
    fn bin(&self, b: &Aabb) -> usize {
        let c = b.min[self.axis] + b.max[self.axis];
        (((c - self.lo) * self.scale) as usize).min(BINS - 1)
    }
}

/// Bins per axis of the splits between parts.
const BINS: usize = 32;

/// The splits between parts are chosen on every `n / SAMPLES`-th primitive (at least every one).
const SAMPLES: usize = 1 << 14;

/// Splits the primitives into at most `parts` groups by binned SAH splits over their centroids
/// (Wald, "On fast Construction of SAH-based Bounding Volume Hierarchies", RT 2007), chosen on a
/// regular sample of them, each split giving its sides a share of the parts in proportion to
/// their samples. Returns the groups, each in input order, and the tree of splits over them. A
/// group whose sampled centroids all coincide is not split.
fn partition(bounds: &[Aabb], parts: usize) -> (Vec<Vec<u32>>, Top) {
    use rayon::prelude::*;
    let n = bounds.len();
    let step = n.div_ceil(SAMPLES).max(1);
    let sample: Vec<u32> = (0..n as u32).step_by(step).collect();
    let mut count = 0;
    let top = split_top(bounds, sample, parts, &mut count);
    if count == 1 {
        return (vec![(0..n as u32).collect()], top);
    }
    let part_of = |b: &Aabb| {
        let mut at = &top;
        loop {
            match at {
                Top::Part(k) => return *k as u8,
                Top::Pair(plane, l, r) => at = if plane.bin(b) < plane.split { l } else { r },
            }
        }
    };
    let ids: Vec<u8> = bounds.par_iter().map(part_of).collect();
    let groups = (0..count as u8)
        .into_par_iter()
        .map(|k| ids.iter().enumerate().filter(|&(_, &id)| id == k).map(|(i, _)| i as u32).collect())
        .collect();
    (groups, top)
}

/// The tree of splits over the sampled primitives `prims` into `parts` groups, numbered from
/// `*count` on.
fn split_top(bounds: &[Aabb], prims: Vec<u32>, parts: usize, count: &mut usize) -> Top {
    let split = if parts > 1 { sah_split(bounds, &prims) } else { None };
    let Some((plane, left, right)) = split else {
        *count += 1;
        return Top::Part(*count - 1);
    };
    drop(prims);
    let share = ((parts * left.len() + (left.len() + right.len()) / 2) / (left.len() + right.len()))
        .clamp(1, parts - 1);
    let l = split_top(bounds, left, share, count);
    let r = split_top(bounds, right, parts - share, count);
    Top::Pair(plane, Box::new(l), Box::new(r))
}

/// The best binned-SAH split of `prims` by centroid and its two sides, each in input order, or
/// `None` when every centroid is the same point.
fn sah_split(bounds: &[Aabb], prims: &[u32]) -> Option<(Plane, Vec<u32>, Vec<u32>)> {
    let centre = |p: u32| {
        let b = &bounds[p as usize];
        Vec3::from(b.min) + Vec3::from(b.max)
    };
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for &p in prims {
        (lo, hi) = (lo.min(centre(p)), hi.max(centre(p)));
    }
    let extent = hi - lo;
    let planes: [Plane; 3] = std::array::from_fn(|axis| Plane {
        axis,
        lo: lo[axis],
        scale: if extent[axis] > 0.0 { BINS as f32 / extent[axis] } else { 0.0 },
        split: 0,
    });
    let mut bins = [[(Aabb::INVALID, 0u32); BINS]; 3];
    for &p in prims {
        let b = &bounds[p as usize];
        for (row, plane) in bins.iter_mut().zip(&planes) {
            let slot = &mut row[plane.bin(b)];
            *slot = (slot.0.union(b), slot.1 + 1);
        }
    }
    // (cost, axis, first bin of the right side)
    let mut best = (f32::INFINITY, 0, 0);
    for (axis, row) in bins.iter().enumerate() {
        if extent[axis] <= 0.0 {
            continue;
        }
        let mut right = [0f32; BINS];
        let (mut acc, mut n) = (Aabb::INVALID, 0u32);
        for k in (1..BINS).rev() {
            acc = acc.union(&row[k].0);
            n += row[k].1;
            right[k] = if n == 0 { f32::INFINITY } else { acc.half_area() * n as f32 };
        }
        let (mut acc, mut n) = (Aabb::INVALID, 0u32);
        for k in 1..BINS {
            acc = acc.union(&row[k - 1].0);
            n += row[k - 1].1;
            let cost = if n == 0 { f32::INFINITY } else { acc.half_area() * n as f32 + right[k] };
            if cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    if !best.0.is_finite() {
        return None;
    }
    let [x, y, z] = planes;
    let plane = Plane { split: best.2, ..[x, y, z].into_iter().nth(best.1).expect("an axis") };
    let (left, right) = prims.iter().partition(|&&p| plane.bin(&bounds[p as usize]) < plane.split);
    Some((plane, left, right))
}

/// Joins the flattened trees of the parts under `top`, the tree of the splits between them.
/// The top tree's nodes come first, then each part's nodes in order; the primitive arrays are
/// the parts' in order.
fn join(mut parts: Vec<Flattened>, top: &Top) -> Flattened {
    if parts.len() == 1 {
        return parts.pop().expect("one part");
    }
    // Where each part's nodes after its root start, and its primitives' offsets.
    let top_len = 2 * parts.len() - 1;
    let mut base = Vec::with_capacity(parts.len());
    let (mut at, mut tri, mut sph) = (top_len, 0, 0);
    for p in &parts {
        base.push((at, tri as u32, sph as u32));
        at += p.nodes.len() - 1;
        tri += p.triangle_order.len();
        sph += p.sphere_order.len();
    }
    let moved = |n: &Node, (at, tri, sph): (usize, u32, u32)| -> Node {
        let first = match n.packed >> KIND_SHIFT {
            INNER => (at + n.first as usize - 1) as u32,
            TRIANGLES => n.first + tri,
            SPHERES => n.first + sph,
            _ => n.first,
        };
        Node { first, ..*n }
    };
    let mut out = Flattened {
        nodes: Vec::with_capacity(at),
        triangle_order: Vec::with_capacity(tri),
        sphere_order: Vec::with_capacity(sph),
        depth: 0,
    };
    out.nodes.push(Node::new(&Aabb::INVALID, 0, TRIANGLES, 0));
    /// Places the tree of splits at `dst` over the parts' roots; returns its depth down to the
    /// parts' leaves.
    fn place(top: &Top, dst: usize, nodes: &mut Vec<Node>, roots: &[Node], depths: &[usize]) -> usize {
        match top {
            Top::Part(k) => {
                nodes[dst] = roots[*k];
                depths[*k]
            }
            Top::Pair(_, a, b) => {
                let pair = push_pair(nodes);
                let da = place(a, pair as usize, nodes, roots, depths);
                let db = place(b, pair as usize + 1, nodes, roots, depths);
                set_inner(nodes, dst, pair);
                1 + da.max(db)
            }
        }
    }
    let roots: Vec<Node> = parts.iter().zip(&base).map(|(p, &b)| moved(&p.nodes[0], b)).collect();
    let depths: Vec<usize> = parts.iter().map(|p| p.depth).collect();
    out.depth = place(top, 0, &mut out.nodes, &roots, &depths);
    debug_assert_eq!(out.nodes.len(), top_len);
    for (p, &b) in parts.iter().zip(&base) {
        out.nodes.extend(p.nodes[1..].iter().map(|n| moved(n, b)));
        out.triangle_order.extend_from_slice(&p.triangle_order);
        out.sphere_order.extend_from_slice(&p.sphere_order);
    }
    out
}

/// A rayon pool of `threads` workers for the compile's parallel stages, at most one per core (0:
/// one per core): the compile only computes, so more workers than cores would only cost their
/// stacks (with nested pools of 256 each, `rt --threads 256` came within 2 % of a 2 GiB
/// address-space limit, tests/reliability.rs). The tree never depends on the count. `None` when the caller already
/// runs on a pool of that size (the build inside the compile's stages): [`install`] then runs
/// on it. When no thread can be started, the calling thread is the pool's one worker; `None`
/// if even that fails (then [`install`] runs on the calling thread).
pub(crate) fn pool(threads: usize) -> Option<rayon::ThreadPool> {
    let cores = crate::util::pool::cores();
    let threads = if threads == 0 { cores } else { threads.min(cores) };
    if rayon::current_thread_index().is_some() && rayon::current_num_threads() == threads {
        return None;
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("rt-build-{i}"))
        .build()
        .or_else(|_| rayon::ThreadPoolBuilder::new().num_threads(1).use_current_thread().build())
        .ok()
}

/// Runs `f` on `pool`, or on the calling thread without one.
pub(crate) fn install<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(pool) => pool.install(f),
        None => f(),
    }
}

/// Groups of more primitives than this with exactly one centroid are handed to obvhs as one box.
/// PLOC pairs each cluster with its nearest neighbour, and among identical boxes every
/// neighbour is nearest: the pairs rarely agree, and a build over 2·10^4 copies of one triangle
/// took 31 s (quadratic). Such a group is split by count instead (below the box obvhs places).
pub const COINCIDENT_GROUP: usize = 8;

/// Most primitives in one leaf of a group split by count (the leaf size of obvhs's presets).
pub const SPLIT_LEAF: usize = 8;

/// What the obvhs build sees when some centroids are shared by more than [`COINCIDENT_GROUP`]
/// primitives: one unit per such group and one per other primitive.
struct Units {
    /// Box of each unit (the union of its primitives' boxes).
    bounds: Vec<Aabb>,
    /// Primitives of unit `u`: `members[start[u]..start[u + 1]]`, in input order.
    start: Vec<u32>,
    members: Vec<u32>,
}

impl Units {
    /// `None` when no centroid is shared by more than [`COINCIDENT_GROUP`] primitives (the usual
    /// case, found with one pass over a hash table of the centroids).
    fn coincident(bounds: &[Aabb]) -> Option<Units> {
        // The centroid's bits, doubled (min + max): equal floats, equal keys (+0 for -0).
        let key = |b: &Aabb| {
            let c = (Vec3::from(b.min) + Vec3::from(b.max)) + Vec3::ZERO;
            [c.x.to_bits(), c.y.to_bits(), c.z.to_bits()]
        };
        let n = bounds.len();
        let size = (2 * n).next_power_of_two().max(16);
        let mut table = vec![u32::MAX; size];
        // The first primitive with each centroid, and the size of its group.
        let mut first = vec![0u32; n];
        let mut count = vec![0u32; n];
        for (i, b) in bounds.iter().enumerate() {
            let k = key(b);
            let hash = (u64::from(k[0]).wrapping_mul(0x9e37_79b9_7f4a_7c15)
                ^ u64::from(k[1]).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
                ^ u64::from(k[2]).wrapping_mul(0x1656_67b1_9e37_79f9))
            .rotate_left(29);
            let mut slot = hash as usize & (size - 1);
            loop {
                let at = table[slot];
                if at == u32::MAX {
                    table[slot] = i as u32;
                    first[i] = i as u32;
                    break;
                }
                if key(&bounds[at as usize]) == k {
                    first[i] = at;
                    break;
                }
                slot = (slot + 1) & (size - 1);
            }
            count[first[i] as usize] += 1;
        }
        drop(table);
        if count.iter().all(|&c| c as usize <= COINCIDENT_GROUP) {
            return None;
        }
        // Units in order of their first primitive; `unit` maps a group's first primitive to it.
        let big = |i: usize| count[first[i] as usize] as usize > COINCIDENT_GROUP;
        let mut unit = vec![u32::MAX; n];
        let mut sizes: Vec<u32> = Vec::new();
        let mut unit_bounds: Vec<Aabb> = Vec::new();
        for (i, b) in bounds.iter().enumerate() {
            let u = if big(i) { first[i] as usize } else { i };
            if unit[u] == u32::MAX {
                unit[u] = sizes.len() as u32;
                sizes.push(0);
                unit_bounds.push(Aabb::INVALID);
            }
            let k = unit[u] as usize;
            sizes[k] += 1;
            unit_bounds[k] = unit_bounds[k].union(b);
        }
        let mut start = Vec::with_capacity(sizes.len() + 1);
        start.push(0u32);
        for s in &sizes {
            start.push(start.last().expect("starts with 0") + s);
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; n];
        for i in 0..n {
            let k = unit[if big(i) { first[i] as usize } else { i }] as usize;
            members[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        Some(Units { bounds: unit_bounds, start, members })
    }

    fn members(&self, unit: usize) -> &[u32] {
        &self.members[self.start[unit] as usize..self.start[unit + 1] as usize]
    }
}

/// The surface-area cost of a tree: the sum over nodes of their area over the root's, 1 per
/// inner node and 1 per primitive of a leaf (`traversal_cost` 1 against an intersection of 1).
pub fn sah_cost(nodes: &[Node]) -> f64 {
    let area = |n: &Node| {
        let d =
            [n.max[0] - n.min[0], n.max[1] - n.min[1], n.max[2] - n.min[2]].map(|v| f64::from(v.max(0.0)));
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    };
    let root = area(&nodes[0]).max(f64::MIN_POSITIVE);
    nodes
        .iter()
        .map(|n| match n.kind() {
            NodeKind::Triangles { count, .. } | NodeKind::Spheres { count, .. } => area(n) * f64::from(count),
            _ => area(n),
        })
        .sum::<f64>()
        / root
}

/// obvhs's own sequence (`bvh2::builder::build_bvh2`): PLOC over Morton-sorted boxes,
/// reinsertion, leaf collapse, reinsertion again. The leaves are made here from `boxes`, as
/// `PlocBuilder::build` makes them, so that `boxes` is freed before the build's arrays exist.
///
/// Boxes that span more than `f32` holds (a union wider than `f32::MAX` on some axis, or
/// infinite: a primitive placed beyond the range by its transform) are built over clamped to
/// the finite range and at a quarter of their size, and the tree is then refitted to them: over
/// such a union an area is ∞·0 (NaN) where another axis is flat, and PLOC paired a node whose
/// costs were all NaN with itself and indexed past its arrays. The smaller boxes only steer the
/// tree's shape; the boxes the tree keeps are the unions of `boxes` themselves.
fn build_bvh2(mut boxes: Vec<Aabb>, params: BvhBuildParams) -> Bvh2 {
    use obvhs::bvh2::{leaf_collapser::collapse, node::Bvh2Node, reinsertion::ReinsertionOptimizer};
    use obvhs::ploc::{PlocBuilder, PlocSearchDistance};
    use rayon::prelude::*;
    let n = boxes.len();
    // The union is exact in any order, so it is the box obvhs would compute itself.
    let mut total =
        boxes.par_iter().fold(Aabb::empty, |t, b| t.union(b)).reduce(Aabb::empty, |a, b| a.union(&b));
    let beyond_range = !total.diagonal().is_finite();
    let original = beyond_range.then(|| {
        let original = boxes.clone();
        let (lo, hi) = (glam::Vec3A::splat(-f32::MAX), glam::Vec3A::splat(f32::MAX));
        let quarter = |b: &Aabb| Aabb::new(b.min.clamp(lo, hi) * 0.25, b.max.clamp(lo, hi) * 0.25);
        boxes.par_iter_mut().for_each(|b| *b = quarter(b));
        total = quarter(&total);
        original
    });
    // obvhs scales each axis of its Morton grid to the box it is given, so over a flat or
    // long box (a part of a closed surface, a row of copies) the grid's cells stretch with the
    // box and PLOC's neighbours in curve order lie farther apart in space. A cube on the box
    // keeps the cells cubes (SAH cost at very-fast: bumpy-1m 61.56 -> 57.49, docs/performance-log.md).
    let edge = total.diagonal().max_element();
    let total = Aabb::new(total.min, total.min + glam::Vec3A::splat(edge));
    // Zeroed allocations, as obvhs makes them: pages the build never writes are never touched.
    let mut builder = PlocBuilder::with_capacity(n);
    builder.current_nodes.par_iter_mut().zip(boxes.par_iter()).enumerate().for_each(|(i, (node, b))| {
        *node = Bvh2Node::new(*b, 1, i as u32);
    });
    drop(boxes);
    let mut bvh2 = Bvh2::zeroed(n);
    bvh2.reset_for_reuse(n, Some((0..n as u32).collect()));
    let (precision, threshold) = (params.sort_precision, params.search_depth_threshold);
    match params.ploc_search_distance {
        PlocSearchDistance::Minimum => {
            builder.build_ploc_from_leaves::<1, false>(&mut bvh2, total, precision, threshold)
        }
        PlocSearchDistance::VeryLow => {
            builder.build_ploc_from_leaves::<2, false>(&mut bvh2, total, precision, threshold)
        }
        PlocSearchDistance::Low => {
            builder.build_ploc_from_leaves::<6, false>(&mut bvh2, total, precision, threshold)
        }
        PlocSearchDistance::Medium => {
            builder.build_ploc_from_leaves::<14, false>(&mut bvh2, total, precision, threshold)
        }
        PlocSearchDistance::High => {
            builder.build_ploc_from_leaves::<24, false>(&mut bvh2, total, precision, threshold)
        }
        PlocSearchDistance::VeryHigh => {
            builder.build_ploc_from_leaves::<32, false>(&mut bvh2, total, precision, threshold)
        }
    }
    drop(builder);
    let mut reinsertion = ReinsertionOptimizer::default();
    reinsertion.run(&mut bvh2, params.reinsertion_batch_ratio, None);
    collapse(&mut bvh2, params.max_prims_per_leaf.clamp(1, 255), params.collapse_traversal_cost);
    let ratio = params.reinsertion_batch_ratio * params.post_collapse_reinsertion_batch_ratio_multiplier;
    reinsertion.run(&mut bvh2, ratio, None);
    if let Some(original) = original {
        for leaf in bvh2.nodes.iter_mut().filter(|n| n.is_leaf()) {
            let slots = leaf.first_index as usize..(leaf.first_index + leaf.prim_count) as usize;
            let own = bvh2.primitive_indices[slots]
                .iter()
                .fold(Aabb::INVALID, |u, &i| u.union(&original[i as usize]));
            leaf.set_aabb(own);
        }
        bvh2.refit_all();
    }
    bvh2
}

/// Our layout from obvhs's tree; `units`, if given, are what its leaves index (else primitives).
/// `prims` maps the indices the build saw (units' members, or the leaves' indices) to primitives.
fn flatten(
    bvh2: &Bvh2,
    units: Option<&Units>,
    prims: &[u32],
    bounds: &[Aabb],
    objects: &[u32],
    n_tri: usize,
) -> Flattened {
    let triangles = prims.iter().filter(|&&p| (p as usize) < n_tri).count();
    let mut nodes = Vec::with_capacity(bvh2.nodes.len());
    nodes.push(Node::new(&Aabb::INVALID, 0, TRIANGLES, 0));
    let mut out = Flattened {
        nodes,
        triangle_order: Vec::with_capacity(triangles),
        sphere_order: Vec::with_capacity(prims.len() - triangles),
        depth: 0,
    };
    // (obvhs node, our slot, its level from 1)
    let mut work = vec![(0usize, 0usize, 1usize)];
    let mut groups: Vec<(u32, u32, usize)> = Vec::new();
    while let Some((src, dst, level)) = work.pop() {
        let node = &bvh2.nodes[src];
        if node.is_leaf() {
            // Group the leaf's primitives by (kind, object); each group becomes one of our leaves.
            groups.clear();
            for k in 0..node.prim_count {
                let index = bvh2.primitive_indices[(node.first_index + k) as usize] as usize;
                let alone = [index as u32];
                let unit = units.map_or(&alone[..], |u| u.members(index));
                for &local in unit {
                    let prim = prims[local as usize] as usize;
                    let kind = if prim < n_tri { TRIANGLES } else { SPHERES };
                    groups.push((kind, objects.get(prim).copied().unwrap_or(0), prim));
                }
            }
            groups.sort_unstable();
            // Most leaves are one run: one kind, one object, at most SPLIT_LEAF primitives.
            let key = |g: Option<&(u32, u32, usize)>| g.map(|&(kind, object, _)| (kind, object));
            if groups.len() <= SPLIT_LEAF && key(groups.first()) == key(groups.last()) {
                debug_assert_eq!(
                    groups.iter().fold(Aabb::INVALID, |b, &(_, _, p)| b.union(&bounds[p])),
                    *node.aabb(),
                    "an obvhs leaf's box is the union of its primitives'"
                );
                out.nodes[dst] = leaf_in(&mut out, &groups, node.aabb(), n_tri);
                out.depth = out.depth.max(level);
                continue;
            }
            // A run of one kind and object is one leaf, or several of at most SPLIT_LEAF
            // primitives (a group of coincident ones, split by count).
            let mut runs: Vec<&[(u32, u32, usize)]> = groups
                .chunk_by(|a, b| (a.0, a.1) == (b.0, b.1))
                .flat_map(|run| run.chunks(SPLIT_LEAF))
                .collect();
            let below = split_leaf(&mut out, dst, &mut runs, bounds, n_tri);
            out.depth = out.depth.max(level - 1 + below);
        } else {
            let pair = push_pair(&mut out.nodes);
            out.nodes[dst] = Node::new(node.aabb(), pair, INNER, 0);
            let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
            let swapped = order_axis(bvh2.nodes[a].aabb(), bvh2.nodes[b].aabb());
            let (left, right) = if swapped.1 { (b, a) } else { (a, b) };
            out.nodes[dst].packed = (INNER << KIND_SHIFT) | swapped.0;
            // Right pushed first so the left subtree is laid out next (depth-first order).
            work.push((right, pair as usize + 1, level + 1));
            work.push((left, pair as usize, level + 1));
        }
    }
    out
}

fn push_pair(nodes: &mut Vec<Node>) -> u32 {
    let first = nodes.len() as u32;
    let placeholder = Node::new(&Aabb::INVALID, 0, TRIANGLES, 0);
    nodes.push(placeholder);
    nodes.push(placeholder);
    first
}

/// Lays out the runs of one obvhs leaf (each run one kind and one object) at `dst`: one run is a
/// leaf; more become a balanced subtree over them. Returns the levels laid out (1 for a leaf).
fn split_leaf(
    out: &mut Flattened,
    dst: usize,
    runs: &mut [&[(u32, u32, usize)]],
    bounds: &[Aabb],
    n_tri: usize,
) -> usize {
    if let [run] = runs {
        out.nodes[dst] = leaf(out, run, bounds, n_tri);
        return 1;
    }
    let (left, right) = runs.split_at_mut(runs.len() / 2);
    let pair = push_pair(&mut out.nodes);
    let below_left = split_leaf(out, pair as usize, left, bounds, n_tri);
    let below_right = split_leaf(out, pair as usize + 1, right, bounds, n_tri);
    set_inner(&mut out.nodes, dst, pair);
    1 + below_left.max(below_right)
}

/// A leaf over one run of primitives of one kind and one object.
fn leaf(out: &mut Flattened, run: &[(u32, u32, usize)], bounds: &[Aabb], n_tri: usize) -> Node {
    let aabb = run.iter().fold(Aabb::INVALID, |b, &(_, _, p)| b.union(&bounds[p]));
    leaf_in(out, run, &aabb, n_tri)
}

/// [`leaf`] whose box is known: an obvhs leaf's, the union of the boxes it was built over (so
/// the primitives' boxes need not be read again, out of input order).
fn leaf_in(out: &mut Flattened, run: &[(u32, u32, usize)], aabb: &Aabb, n_tri: usize) -> Node {
    let (kind, object) = (run[0].0, run[0].1);
    let order = if kind == TRIANGLES { &mut out.triangle_order } else { &mut out.sphere_order };
    let first = order.len() as u32;
    order.extend(run.iter().map(|&(_, _, p)| if kind == TRIANGLES { p } else { p - n_tri } as u32));
    let object = object.min(NO_OBJECT);
    Node::new(aabb, first, kind, object << COUNT_BITS | run.len() as u32)
}

/// The axis with the widest centroid gap between two children, and whether they must be swapped
/// so that the first has the smaller centroid on it.
fn order_axis(a: &Aabb, b: &Aabb) -> (u32, bool) {
    let d = b.center() - a.center();
    let axis = d.abs().max_position();
    (axis as u32, d[axis] < 0.0)
}

/// Makes the node at `dst` the inner node over the pair of children at `pair`, `pair + 1`
/// (already laid out): their union for its box, its children ordered by [`fix_order`].
fn set_inner(nodes: &mut [Node], dst: usize, pair: u32) {
    let bounds = nodes[pair as usize].bounds().union(&nodes[pair as usize + 1].bounds());
    nodes[dst] = Node::new(&bounds, pair, INNER, 0);
    fix_order(nodes, dst);
}

/// Orders the children of the inner node at `at` along their widest centroid gap.
fn fix_order(nodes: &mut [Node], at: usize) {
    let first = nodes[at].first as usize;
    let (axis, swap) = order_axis(&nodes[first].bounds(), &nodes[first + 1].bounds());
    if swap {
        nodes.swap(first, first + 1);
    }
    nodes[at].packed = (INNER << KIND_SHIFT) | axis;
}

/// Depth of the tree (a leaf root has depth 1), by a walk of it: what [`Flattened::depth`] counts
/// as the build lays the tree out.
pub fn depth(nodes: &[Node]) -> usize {
    depth_below(nodes, 0)
}

/// Depth of the subtree at `root`.
fn depth_below(nodes: &[Node], root: usize) -> usize {
    let mut max = 0;
    let mut stack = vec![(root, 1usize)];
    while let Some((i, d)) = stack.pop() {
        max = max.max(d);
        if let NodeKind::Inner { left, .. } = nodes[i].kind() {
            stack.push((left as usize, d + 1));
            stack.push((left as usize + 1, d + 1));
        }
    }
    max
}

/// Children per wide node.
pub const WIDTH: usize = 4;

/// A node of the 4-wide BVH that every fast traversal reads (packet groups and single rays): the
/// bounds of up to four children in SoA form (one row of four `f32` per plane), so that one ray
/// tests all of them at once, or a packet one child box read from its lane. 128 bytes, two cache
/// lines.
///
/// Invariants: lane `i` is a child unless `meta[i]` is [`EMPTY_LANE`]. `meta[i]` has the bit
/// layout of [`Node::packed`] (kind, object, count); an inner child's `child[i]` is the index of
/// its wide node, a leaf's is the first primitive of its range in the triangle or sphere arrays.
/// A leaf holds primitives of one kind and one object.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct WideNode {
    pub min: [[f32; WIDTH]; 3],
    pub max: [[f32; WIDTH]; 3],
    pub child: [u32; WIDTH],
    pub meta: [u32; WIDTH],
}

const _: () = assert!(size_of::<WideNode>() == 128);

/// [`WideNode::meta`] of a lane that holds no child.
pub const EMPTY_LANE: u32 = 3 << KIND_SHIFT;

impl WideNode {
    /// What lane `lane` holds; for an inner child, `left` is the index of its wide node (and
    /// `axis` is 0). Must not be called on an empty lane.
    #[inline(always)]
    pub fn kind(&self, lane: usize) -> NodeKind {
        WideNode::kind_of(self.child[lane], self.meta[lane])
    }

    /// What a lane with `child[lane] == child` and `meta[lane] == meta` holds ([`WideNode::kind`]).
    #[inline(always)]
    pub fn kind_of(child: u32, meta: u32) -> NodeKind {
        let count = meta & COUNT_MASK;
        match meta >> KIND_SHIFT {
            INNER => NodeKind::Inner { left: child, axis: 0 },
            TRIANGLES => NodeKind::Triangles { first: child, count },
            SPHERES => NodeKind::Spheres { first: child, count },
            _ => NodeKind::Instance { index: child },
        }
    }

    /// The object of a leaf child ([`Node::object`]).
    #[inline(always)]
    pub fn object(&self, lane: usize) -> u32 {
        (self.meta[lane] & LOW_BITS) >> COUNT_BITS
    }

    /// Bit `i` set when lane `i` holds a child.
    #[inline(always)]
    pub fn valid(&self) -> u32 {
        crate::simd::ne4_bits(self.meta, EMPTY_LANE)
    }

    /// Whether lane `lane` is an inner node.
    #[inline(always)]
    pub fn is_inner(&self, lane: usize) -> bool {
        self.meta[lane] >> KIND_SHIFT == INNER
    }
}

/// Collapses the binary tree into a 4-wide one: each wide node takes its binary node's children
/// and keeps opening the inner child of largest surface area until it has four (the collapse of
/// Wald, Benthin and Boulos, "Getting Rid of Packets", RT 2008).
/// Lanes keep the depth-first order of the binary tree.
///
/// Returns the wide nodes and the depth of the wide tree.
pub fn widen(nodes: &[Node]) -> (Vec<WideNode>, usize) {
    widen_from(nodes, 0)
}

/// [`widen`] on `threads` threads (0: one per core) for trees of `SHARED_WALK_FROM` binary
/// nodes or more (smaller ones are collapsed by `widen`): the top wide nodes one at a time until
/// `WIDEN_SUBTREES` subtrees are left, then those on the threads, each laid out as `widen`
/// lays out a tree and appended in order. The same lanes as `widen`'s; the nodes below the top
/// come in another order.
pub fn widen_on(nodes: &[Node], threads: usize) -> (Vec<WideNode>, usize) {
    if threads == 1 || nodes.len() < SHARED_WALK_FROM {
        return widen(nodes);
    }
    widen_shared(nodes, threads)
}

/// Binary nodes from which [`widen_on`] shares the walk out. Below it the
/// serial walk is faster: on scene7's 47,829 nodes the collapse took 0.53 ms on one thread and
/// 0.66–0.88 ms (1.9 ms at worst) shared out on two, the second worker's wake-up and the copy
/// into place costing more than the half it saves; on 475k–486k nodes 11.5–12.4 ms against
/// 7.6–8.7 ms (docs/performance-log.md).
const SHARED_WALK_FROM: usize = 1 << 17;

/// [`widen_on`] on `threads` threads whatever the tree's size.
fn widen_shared(nodes: &[Node], threads: usize) -> (Vec<WideNode>, usize) {
    use rayon::prelude::*;
    if nodes.len() < 4 * WIDEN_SUBTREES {
        return widen(nodes);
    }
    let mut wide = vec![empty_wide()];
    let mut work = VecDeque::from([(0usize, 0usize, 1usize)]);
    let mut depth = grow(nodes, &mut wide, &mut work, Order::BreadthFirst, WIDEN_SUBTREES);
    let work: Vec<(usize, usize, usize)> = work.into();
    let pool = pool(threads);
    let subtrees = || -> Vec<(Vec<WideNode>, usize)> {
        work.par_iter()
            .map(|&(src, _, d)| {
                let (sub, sub_depth) = widen_from(nodes, src);
                (sub, d - 1 + sub_depth)
            })
            .collect()
    };
    let subtrees = install(pool.as_ref(), subtrees);
    // Subtree k's node j > 0 lands at base[k] + j; the copies are written on the workers, so
    // that the first touches of the new pages are shared out too.
    let mut base = Vec::with_capacity(subtrees.len());
    let mut end = wide.len();
    for ((_, dst, _), (sub, sub_depth)) in work.iter().zip(&subtrees) {
        depth = depth.max(*sub_depth);
        base.push(end - 1);
        wide[*dst] = shifted(&sub[0], (end - 1) as u32);
        end += sub.len() - 1;
    }
    let first = wide.len();
    let tail = (first..end).into_par_iter().map(|i| {
        let k = base.partition_point(|&b| b < i) - 1;
        shifted(&subtrees[k].0[i - base[k]], base[k] as u32)
    });
    install(pool.as_ref(), || wide.par_extend(tail));
    (wide, depth)
}

/// `w` with its inner children's indices moved up by `base`.
fn shifted(w: &WideNode, base: u32) -> WideNode {
    let mut w = *w;
    for lane in 0..WIDTH {
        if w.is_inner(lane) {
            w.child[lane] += base;
        }
    }
    w
}

/// Subtrees [`widen_on`] shares out among its threads.
const WIDEN_SUBTREES: usize = 64;

/// The wide tree of the binary subtree at `root`, laid out depth first from index 0, and its
/// depth.
fn widen_from(nodes: &[Node], root: usize) -> (Vec<WideNode>, usize) {
    let mut wide = vec![empty_wide()];
    let depth = grow(nodes, &mut wide, &mut VecDeque::from([(root, 0, 1)]), Order::DepthFirst, usize::MAX);
    (wide, depth)
}

/// Which end of the work queue [`grow`] takes the next node from.
#[derive(Clone, Copy)]
enum Order {
    DepthFirst,
    BreadthFirst,
}

/// Makes wide nodes from `work` (binary node, wide slot, depth of the slot) in `order`, each
/// inner child given a new slot at the end of `wide` and queued, until `work` is empty or holds
/// `until` items. Returns the deepest slot made.
fn grow(
    nodes: &[Node],
    wide: &mut Vec<WideNode>,
    work: &mut VecDeque<(usize, usize, usize)>,
    order: Order,
    until: usize,
) -> usize {
    let mut depth = 1;
    while work.len() < until {
        let next = match order {
            Order::DepthFirst => work.pop_back(),
            Order::BreadthFirst => work.pop_front(),
        };
        let Some((src, dst, d)) = next else { break };
        depth = depth.max(d);
        let node = wide_node(nodes, src, &mut |k| {
            wide.push(empty_wide());
            work.push_back((k, wide.len() - 1, d + 1));
            wide.len() - 1
        });
        wide[dst] = node;
    }
    depth
}

/// The wide node over binary node `src`: its children, then the inner child of largest surface
/// area opened until there are [`WIDTH`]. `slot(k)` gives the wide index of inner child `k`.
fn wide_node(nodes: &[Node], src: usize, slot: &mut dyn FnMut(usize) -> usize) -> WideNode {
    let area = |n: &Node| {
        let d = [n.max[0] - n.min[0], n.max[1] - n.min[1], n.max[2] - n.min[2]];
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    };
    let mut kids = [0usize; WIDTH];
    let mut len = match nodes[src].kind() {
        NodeKind::Inner { left, .. } => {
            kids[..2].copy_from_slice(&[left as usize, left as usize + 1]);
            2
        }
        _ => {
            kids[0] = src;
            1
        }
    };
    while len < WIDTH {
        let open = kids[..len]
            .iter()
            .enumerate()
            .filter(|(_, k)| !nodes[**k].is_leaf())
            .max_by(|a, b| area(&nodes[*a.1]).total_cmp(&area(&nodes[*b.1])))
            .map(|(i, _)| i);
        let Some(i) = open else { break };
        let NodeKind::Inner { left, .. } = nodes[kids[i]].kind() else { unreachable!() };
        kids.copy_within(i + 1..len, i + 2);
        kids[i] = left as usize;
        kids[i + 1] = left as usize + 1;
        len += 1;
    }
    let mut node = empty_wide();
    for (lane, &k) in kids[..len].iter().enumerate() {
        let n = &nodes[k];
        for a in 0..3 {
            node.min[a][lane] = n.min[a];
            node.max[a][lane] = n.max[a];
        }
        node.meta[lane] = n.packed;
        node.child[lane] = if n.is_leaf() {
            n.first
        } else {
            node.meta[lane] = INNER << KIND_SHIFT;
            slot(k) as u32
        };
    }
    node
}

fn empty_wide() -> WideNode {
    WideNode {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::NEG_INFINITY; WIDTH]; 3],
        child: [u32::MAX; WIDTH],
        meta: [EMPTY_LANE; WIDTH],
    }
}

#[cfg(test)]
mod tests {
    use super::BvhQuality::{self, *};
    use super::{Aabb, Flattened, Node, NodeKind, Vec3};

    /// `n` small boxes scattered by a fixed linear congruential sequence over a unit cube.
    fn scattered(n: usize) -> Vec<Aabb> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let lo = Vec3::new(next(), next(), next());
                Aabb::new(lo.into(), (lo + Vec3::splat(0.01 * next())).into())
            })
            .collect()
    }

    /// Every node reached once, each child's box inside its parent's, each primitive in exactly
    /// one leaf whose box holds its box.
    fn check(flat: &Flattened, boxes: &[Aabb], n_tri: usize) {
        assert_eq!(flat.depth, super::depth(&flat.nodes), "the depth counted in the build is the walked one");
        let contains =
            |outer: &Node, b: &Aabb| (0..3).all(|a| outer.min[a] <= b.min[a] && b.max[a] <= outer.max[a]);
        let mut reached = vec![false; flat.nodes.len()];
        let mut placed = vec![false; boxes.len()];
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            assert!(!std::mem::replace(&mut reached[i], true), "node {i} reached twice");
            let node = &flat.nodes[i];
            match node.kind() {
                NodeKind::Inner { left, .. } => {
                    for c in [left as usize, left as usize + 1] {
                        assert!(contains(node, &flat.nodes[c].bounds()), "node {i}: child {c} outside");
                        stack.push(c);
                    }
                }
                kind => {
                    let (first, count, spheres) = match kind {
                        NodeKind::Triangles { first, count } => (first, count, false),
                        NodeKind::Spheres { first, count } => (first, count, true),
                        k => panic!("node {i}: {k:?}"),
                    };
                    let mut union = Aabb::INVALID;
                    for k in first..first + count {
                        let p = if spheres {
                            flat.sphere_order[k as usize] as usize + n_tri
                        } else {
                            flat.triangle_order[k as usize] as usize
                        };
                        assert!(!std::mem::replace(&mut placed[p], true), "primitive {p} placed twice");
                        assert!(contains(node, &boxes[p]), "leaf {i}: primitive {p} outside");
                        union = union.union(&boxes[p]);
                    }
                    // Exactly their union, whether taken from obvhs's leaf or made anew.
                    assert_eq!(node.bounds(), union, "leaf {i}: the box of its primitives");
                }
            }
        }
        assert!(placed.iter().all(|&p| p), "every primitive placed");
        assert!(reached.iter().all(|&r| r), "every node reachable");
    }

    #[test]
    fn compile_pools_have_at_most_a_worker_per_core_and_are_not_nested() {
        let cores = crate::util::pool::cores();
        let outer = super::pool(10_000).expect("a pool");
        assert_eq!(outer.current_num_threads(), cores);
        // Inside it, a stage asking for as many (or more) workers runs on it instead of a new pool.
        outer.install(|| {
            assert!(super::pool(10_000).is_none());
            assert!(super::pool(cores).is_none());
        });
        if cores > 1 {
            outer.install(|| assert_eq!(super::pool(1).map(|p| p.current_num_threads()), Some(1)));
        }
    }

    #[test]
    fn parts_follow_the_primitive_count() {
        use super::{MAX_PARTS, PART_SIZE, part_count};
        assert_eq!(part_count(1), 1);
        assert_eq!(part_count(2 * PART_SIZE - 1), 1);
        assert_eq!(part_count(2 * PART_SIZE), 2);
        assert_eq!(part_count(100_000), 4);
        assert_eq!(part_count(1_000_000), MAX_PARTS);
    }

    #[test]
    fn a_partitioned_build_places_every_primitive_once_whatever_the_threads() {
        // 70,000 primitives: four parts; the last 5,000 are spheres.
        let boxes = scattered(70_000);
        let n_tri = 65_000;
        let bound = |i: usize| boxes[i];
        let one = super::build(boxes.len(), &bound, n_tri, &[], VeryFast, 1);
        check(&one, &boxes, n_tri);
        let two = super::build(boxes.len(), &bound, n_tri, &[], VeryFast, 2);
        assert_eq!(one.nodes, two.nodes);
        assert_eq!((one.triangle_order, one.sphere_order), (two.triangle_order, two.sphere_order));
        // Leaves split by object when asked.
        let objects: Vec<u32> = (0..boxes.len() as u32).map(|i| i % 3).collect();
        let split = super::build(boxes.len(), &bound, n_tri, &objects, Fast, 2);
        check(&split, &boxes, n_tri);
        for n in split.nodes.iter().filter(|n| n.is_leaf()) {
            let NodeKind::Triangles { first, count } = n.kind() else { continue };
            let objs = (first..first + count).map(|k| objects[split.triangle_order[k as usize] as usize]);
            assert!(objs.clone().all(|o| o == n.object()), "a leaf of one object");
        }
    }

    #[test]
    fn parts_cost_the_tree_little() {
        // The same boxes in one piece and in 4 parts: the parts' tree within 10 % of the SAH cost
        // (7.5 % above here; 10 % below on copies-beast, 6 % above on bumpy-1m).
        let boxes = scattered(70_000);
        let bound = |i: usize| boxes[i];
        let one = super::build_in_parts(boxes.len(), &bound, boxes.len(), &[], VeryFast, 2, 1);
        let parts = super::build(boxes.len(), &bound, boxes.len(), &[], VeryFast, 2);
        check(&one, &boxes, boxes.len());
        assert!(parts.nodes.len() != one.nodes.len() || parts.nodes != one.nodes, "a different tree");
        let (a, b) = (super::sah_cost(&one.nodes), super::sah_cost(&parts.nodes));
        assert!(b < a * 1.10, "SAH cost {b} in parts against {a} in one piece");
    }

    #[test]
    fn large_builds_collapse_into_fewer_larger_leaves() {
        // The same scattered boxes but one: the build of `LARGE_COLLAPSE_FROM` collapses at the
        // large trees' cost, the build of one box fewer at obvhs's.
        let boxes = scattered(super::LARGE_COLLAPSE_FROM);
        let leaves = |nodes: &[super::Node]| nodes.iter().filter(|n| n.is_leaf()).count();
        let large = super::build(boxes.len(), &|i| boxes[i], boxes.len(), &[], VeryFast, 2);
        let small = super::build(boxes.len() - 1, &|i| boxes[i], boxes.len() - 1, &[], VeryFast, 2);
        check(&large, &boxes, boxes.len());
        let (a, b) = (leaves(&small.nodes), leaves(&large.nodes));
        assert!(b * 10 < a * 9, "{b} leaves at the large cost against {a}: at least 10% fewer");
    }

    #[test]
    fn the_wide_tree_on_threads_has_the_lanes_of_the_serial_one() {
        let boxes = scattered(70_000);
        let flat = super::build(boxes.len(), &|i| boxes[i], boxes.len(), &[], VeryFast, 2);
        let (serial, serial_depth) = super::widen(&flat.nodes);
        let (threaded, threaded_depth) = super::widen_shared(&flat.nodes, 2);
        assert_eq!((serial.len(), serial_depth), (threaded.len(), threaded_depth));
        assert_eq!(flat.depth, super::depth(&flat.nodes));
        assert!(serial.len() > 4 * super::WIDEN_SUBTREES, "big enough to be shared out");
        // Walked from the root in lane order, the two trees are the same.
        let mut stack = vec![(0usize, 0usize)];
        let mut walked = 0;
        while let Some((a, b)) = stack.pop() {
            walked += 1;
            let (x, y) = (&serial[a], &threaded[b]);
            assert_eq!((x.min, x.max, x.meta), (y.min, y.max, y.meta), "wide nodes {a} and {b}");
            for lane in 0..super::WIDTH {
                if x.valid() & (1 << lane) == 0 {
                    continue;
                }
                if x.is_inner(lane) {
                    stack.push((x.child[lane] as usize, y.child[lane] as usize));
                } else {
                    assert_eq!(x.child[lane], y.child[lane], "leaf lane {lane} of {a}");
                }
            }
        }
        assert_eq!(walked, serial.len());
    }

    #[test]
    fn parts_of_extreme_coordinates_place_every_primitive_once() {
        // Boxes near f32::MAX (the doubled centroid `min + max` overflows to infinity), boxes of
        // subnormal size near 0 and ordinary ones, 40,000 in all: two parts or more are asked
        // for, and the splits may find no finite cost; the build must still place every
        // primitive once, inside its leaf's box.
        let unit = scattered(40_000);
        let boxes: Vec<Aabb> = unit
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let scale = match i % 3 {
                    0 => f32::MAX / 2.0,
                    1 => 1e-40,
                    _ => 1.0,
                };
                Aabb::new((Vec3::from(b.min) * scale).into(), (Vec3::from(b.max) * scale).into())
            })
            .collect();
        assert!(boxes.iter().any(|b| (b.min[0] + b.max[0]).is_infinite()), "some centroids overflow");
        for threads in [1, 2] {
            let flat = super::build(boxes.len(), &|i| boxes[i], boxes.len(), &[], VeryFast, threads);
            check(&flat, &boxes, boxes.len());
        }
    }

    #[test]
    fn boxes_beyond_the_range_of_f32_build_under_every_preset() {
        // Flat boxes (no depth in z) from y = -3e38 to +3e38, some infinitely tall: a box over
        // two of them is infinitely tall and 0 deep, so its area is ∞·0, NaN, unless the build
        // avoids it. A NaN cost paired a node with itself in obvhs's PLOC and indexed past its
        // arrays (a fuzzed scene: `scale 60 3.4e38 60` on a dome of 4k triangles, under
        // `scale 60 60 60`). Each preset, one part and several.
        let boxes: Vec<Aabb> = scattered(3_000)
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let y = if i % 2 == 0 { 3e38 } else { -3e38 } * Vec3::from(b.min).y;
                let lo = Vec3::new(b.min[0], y, 0.0);
                // Every tenth reaches infinity, as a vertex scaled past the range does.
                let tall = if i % 10 == 0 { f32::INFINITY } else { 1e36 };
                Aabb::new(lo.into(), (lo + Vec3::new(0.01, tall, 0.0)).into())
            })
            .collect();
        let union = boxes.iter().fold(Aabb::INVALID, |u, b| u.union(b));
        assert!(union.diagonal().y.is_infinite() && union.diagonal().z == 0.0, "the span overflows");
        for preset in [Fastest, VeryFast, Fast, Medium, Slow, VerySlow] {
            for parts in [1, 4] {
                let flat =
                    super::build_in_parts(boxes.len(), &|i| boxes[i], boxes.len(), &[], preset, 2, parts);
                check(&flat, &boxes, boxes.len());
            }
        }
    }

    #[test]
    fn coincident_centroids_stay_in_one_part() {
        // 40,000 boxes: half one box repeated, half scattered; the repeated ones cannot be split
        // apart by centroid, and the build still places every primitive.
        let mut boxes = scattered(20_000);
        boxes
            .extend(std::iter::repeat_n(Aabb::new(Vec3::splat(0.5).into(), Vec3::splat(0.6).into()), 20_000));
        let bound = |i: usize| boxes[i];
        let flat = super::build(boxes.len(), &bound, boxes.len(), &[], VeryFast, 2);
        check(&flat, &boxes, boxes.len());
        let same = vec![boxes[30_000]; 40_000];
        let (parts, _) = super::partition(&same, 2);
        assert_eq!(parts.len(), 1);
        let flat = super::build(same.len(), &|i| same[i], same.len(), &[], VeryFast, 2);
        check(&flat, &same, same.len());
    }

    #[test]
    fn auto_follows_the_rays_per_primitive() {
        let n = 1_000_000;
        let pick = |per_primitive: f64| BvhQuality::for_work((per_primitive * n as f64) as u64, n);
        assert_eq!(pick(0.0), VeryFast);
        assert_eq!(pick(super::AUTO_FAST_FROM * 0.99), VeryFast);
        assert_eq!(pick(super::AUTO_FAST_FROM), Fast);
        assert_eq!(pick(super::AUTO_MEDIUM_FROM * 0.99), Fast);
        assert_eq!(pick(super::AUTO_MEDIUM_FROM), Medium);
        assert_eq!(pick(1e6), Medium);
        // Small scenes: medium whatever the rays.
        assert_eq!(BvhQuality::for_work(0, 4095), Medium);
        assert_eq!(BvhQuality::for_work(0, 4096), VeryFast);
        assert_eq!(BvhQuality::for_work(u64::MAX, 0), Medium);
    }

    #[test]
    fn a_preset_resolves_to_itself() {
        for preset in [Fastest, VeryFast, Fast, Medium, Slow, VerySlow] {
            assert_eq!(preset.resolve(0, 1 << 20), preset);
            assert_eq!(preset.resolve(u64::MAX, 1 << 20), preset);
        }
        assert_eq!(Auto.resolve(1 << 30, 1 << 20), Medium);
    }
}
