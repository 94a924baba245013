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
    /// Bits 30–31: kind (0 inner, 1 triangle leaf, 2 sphere leaf); bits 0–29: axis or count.
    pub packed: u32,
}

const _: () = assert!(size_of::<Node>() == 32);

const KIND_SHIFT: u32 = 30;
const INNER: u32 = 0;
const TRIANGLES: u32 = 1;
const SPHERES: u32 = 2;
const LOW_BITS: u32 = (1 << KIND_SHIFT) - 1;
/// Leaves: bits 0–7 count the primitives, bits 8–29 name their object.
const COUNT_BITS: u32 = 8;
const COUNT_MASK: u32 = (1 << COUNT_BITS) - 1;
/// The object index of leaves whose object does not fit in 22 bits: never culled.
pub const NO_OBJECT: u32 = LOW_BITS >> COUNT_BITS;

/// What a node holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    Inner { left: u32, axis: u32 },
    Triangles { first: u32, count: u32 },
    Spheres { first: u32, count: u32 },
}

impl Node {
    #[inline(always)]
    pub fn kind(&self) -> NodeKind {
        let low = self.packed & LOW_BITS;
        match self.packed >> KIND_SHIFT {
            INNER => NodeKind::Inner { left: self.first, axis: low },
            TRIANGLES => NodeKind::Triangles { first: self.first, count: low & COUNT_MASK },
            _ => NodeKind::Spheres { first: self.first, count: low & COUNT_MASK },
        }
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
/// million-triangle scenes of different shape (docs/performance.md, "The build preset against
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
}

/// Builds a BVH over `count` primitives, `n_tri` triangles followed by spheres, primitive `i`
/// bounded by `bound(i)`. `objects` gives the object of each primitive in the same order, or is
/// empty when leaves need not be split by object. Pre-splitting is not used: every primitive is
/// in exactly one leaf. The build runs on `threads` threads (0: one per core).
///
/// The boxes are computed on those threads, handed to obvhs as its leaves and freed before its
/// build makes its big arrays, then computed again for our leaves: they would be 32 of the
/// build's 180 bytes per primitive at its peak (peak RSS 214 → 183 MB on 969k triangles).
pub fn build(
    count: usize,
    bound: &(dyn Fn(usize) -> Aabb + Sync),
    n_tri: usize,
    objects: &[u32],
    quality: BvhQuality,
    threads: usize,
) -> Flattened {
    use rayon::prelude::*;
    assert!(objects.is_empty() || objects.len() == count, "one object per primitive, or none");
    if count == 0 {
        let empty = Aabb::INVALID;
        return Flattened {
            nodes: vec![Node::new(&empty, 0, TRIANGLES, 0)],
            triangle_order: Vec::new(),
            sphere_order: Vec::new(),
        };
    }
    let mut params = quality.params();
    params.pre_split = false;
    // obvhs builds on the rayon pool it runs in: one of `threads` workers for this build. When
    // no thread can be started, the calling thread is the pool's one worker.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("rt-build-{i}"))
        .build()
        .or_else(|_| rayon::ThreadPoolBuilder::new().num_threads(1).use_current_thread().build())
        .ok();
    let bounds = || -> Vec<Aabb> { (0..count).into_par_iter().map(bound).collect() };
    let bounds = install(pool.as_ref(), bounds);
    // Large groups of primitives with one centroid are built over as one box each.
    let mut units = Units::coincident(&bounds);
    let boxes = match units.as_mut() {
        Some(units) => {
            drop(bounds);
            std::mem::take(&mut units.bounds)
        }
        None => bounds,
    };
    let bvh2 = install(pool.as_ref(), move || build_bvh2(boxes, params));
    let bounds = install(pool.as_ref(), || -> Vec<Aabb> { (0..count).into_par_iter().map(bound).collect() });
    flatten(&bvh2, units.as_ref(), &bounds, objects, n_tri)
}

/// Runs `f` on `pool`, or on the calling thread without one.
fn install<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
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

/// obvhs's own sequence (`bvh2::builder::build_bvh2`): PLOC over Morton-sorted boxes,
/// reinsertion, leaf collapse, reinsertion again. The leaves are made here from `boxes`, as
/// `PlocBuilder::build` makes them, so that `boxes` is freed before the build's arrays exist.
fn build_bvh2(boxes: Vec<Aabb>, params: BvhBuildParams) -> Bvh2 {
    use obvhs::bvh2::{leaf_collapser::collapse, node::Bvh2Node, reinsertion::ReinsertionOptimizer};
    use obvhs::ploc::{PlocBuilder, PlocSearchDistance};
    use rayon::prelude::*;
    let n = boxes.len();
    // The union is exact in any order, so it is the total box obvhs would compute.
    let total = boxes.par_iter().fold(Aabb::empty, |t, b| t.union(b)).reduce(Aabb::empty, |a, b| a.union(&b));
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
    bvh2
}

/// Our layout from obvhs's tree; `units`, if given, are what its leaves index (else primitives).
fn flatten(bvh2: &Bvh2, units: Option<&Units>, bounds: &[Aabb], objects: &[u32], n_tri: usize) -> Flattened {
    let mut out = Flattened {
        nodes: vec![Node::new(&Aabb::INVALID, 0, TRIANGLES, 0)],
        triangle_order: Vec::new(),
        sphere_order: Vec::new(),
    };
    // (obvhs node, our slot)
    let mut work = vec![(0usize, 0usize)];
    let mut groups: Vec<(u32, u32, usize)> = Vec::new();
    while let Some((src, dst)) = work.pop() {
        let node = &bvh2.nodes[src];
        if node.is_leaf() {
            // Group the leaf's primitives by (kind, object); each group becomes one of our leaves.
            groups.clear();
            for k in 0..node.prim_count {
                let index = bvh2.primitive_indices[(node.first_index + k) as usize] as usize;
                let alone = [index as u32];
                let unit = units.map_or(&alone[..], |u| u.members(index));
                for &prim in unit {
                    let prim = prim as usize;
                    let kind = if prim < n_tri { TRIANGLES } else { SPHERES };
                    groups.push((kind, objects.get(prim).copied().unwrap_or(0), prim));
                }
            }
            groups.sort_unstable();
            // A run of one kind and object is one leaf, or several of at most SPLIT_LEAF
            // primitives (a group of coincident ones, split by count).
            let mut runs: Vec<&[(u32, u32, usize)]> = groups
                .chunk_by(|a, b| (a.0, a.1) == (b.0, b.1))
                .flat_map(|run| run.chunks(SPLIT_LEAF))
                .collect();
            split_leaf(&mut out, dst, &mut runs, bounds, n_tri);
        } else {
            let pair = push_pair(&mut out.nodes);
            out.nodes[dst] = Node::new(node.aabb(), pair, INNER, 0);
            let (a, b) = (node.first_index as usize, node.first_index as usize + 1);
            let swapped = order_axis(bvh2.nodes[a].aabb(), bvh2.nodes[b].aabb());
            let (left, right) = if swapped.1 { (b, a) } else { (a, b) };
            out.nodes[dst].packed = (INNER << KIND_SHIFT) | swapped.0;
            // Right pushed first so the left subtree is laid out next (depth-first order).
            work.push((right, pair as usize + 1));
            work.push((left, pair as usize));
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
/// leaf; more become a balanced subtree over them.
fn split_leaf(
    out: &mut Flattened,
    dst: usize,
    runs: &mut [&[(u32, u32, usize)]],
    bounds: &[Aabb],
    n_tri: usize,
) {
    if let [run] = runs {
        out.nodes[dst] = leaf(out, run, bounds, n_tri);
        return;
    }
    let (left, right) = runs.split_at_mut(runs.len() / 2);
    let pair = push_pair(&mut out.nodes);
    split_leaf(out, pair as usize, left, bounds, n_tri);
    split_leaf(out, pair as usize + 1, right, bounds, n_tri);
    let (a, b) = (&out.nodes[pair as usize], &out.nodes[pair as usize + 1]);
    let union = |n: &Node| Aabb::new(Vec3::from(n.min).into(), Vec3::from(n.max).into());
    out.nodes[dst] = Node::new(&union(a).union(&union(b)), pair, INNER, 0);
    fix_order(&mut out.nodes, dst);
}

/// A leaf over one run of primitives of one kind and one object.
fn leaf(out: &mut Flattened, run: &[(u32, u32, usize)], bounds: &[Aabb], n_tri: usize) -> Node {
    let (kind, object) = (run[0].0, run[0].1);
    let order = if kind == TRIANGLES { &mut out.triangle_order } else { &mut out.sphere_order };
    let first = order.len() as u32;
    let mut aabb = Aabb::INVALID;
    for &(_, _, p) in run {
        order.push(if kind == TRIANGLES { p } else { p - n_tri } as u32);
        aabb = aabb.union(&bounds[p]);
    }
    let object = object.min(NO_OBJECT);
    Node::new(&aabb, first, kind, object << COUNT_BITS | run.len() as u32)
}

/// The axis with the widest centroid gap between two children, and whether they must be swapped
/// so that the first has the smaller centroid on it.
fn order_axis(a: &Aabb, b: &Aabb) -> (u32, bool) {
    let d = b.center() - a.center();
    let axis = d.abs().max_position();
    (axis as u32, d[axis] < 0.0)
}

/// Orders the children of the inner node at `at` along their widest centroid gap.
fn fix_order(nodes: &mut [Node], at: usize) {
    let first = nodes[at].first as usize;
    let bounds = |n: &Node| Aabb::new(Vec3::from(n.min).into(), Vec3::from(n.max).into());
    let (axis, swap) = order_axis(&bounds(&nodes[first]), &bounds(&nodes[first + 1]));
    if swap {
        nodes.swap(first, first + 1);
    }
    nodes[at].packed = (INNER << KIND_SHIFT) | axis;
}

/// Depth of the tree (a leaf root has depth 1); bounds the traversal stack.
pub fn depth(nodes: &[Node]) -> usize {
    let mut max = 0;
    let mut stack = vec![(0usize, 1usize)];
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
            _ => NodeKind::Spheres { first: child, count },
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
    let area = |n: &Node| {
        let d = [n.max[0] - n.min[0], n.max[1] - n.min[1], n.max[2] - n.min[2]];
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    };
    let mut wide = Vec::new();
    // (binary node, wide slot, depth of the slot)
    let mut work = vec![(0usize, 0usize, 1usize)];
    let mut depth = 1;
    wide.push(empty_wide());
    while let Some((src, dst, d)) = work.pop() {
        depth = depth.max(d);
        let mut kids: Vec<usize> = match nodes[src].kind() {
            NodeKind::Inner { left, .. } => vec![left as usize, left as usize + 1],
            _ => vec![src],
        };
        loop {
            if kids.len() >= WIDTH {
                break;
            }
            let open = kids
                .iter()
                .enumerate()
                .filter(|(_, k)| !nodes[**k].is_leaf())
                .max_by(|a, b| area(&nodes[*a.1]).total_cmp(&area(&nodes[*b.1])))
                .map(|(i, _)| i);
            let Some(i) = open else { break };
            let k = kids.remove(i);
            let NodeKind::Inner { left, .. } = nodes[k].kind() else { unreachable!() };
            kids.insert(i, left as usize + 1);
            kids.insert(i, left as usize);
        }
        let mut node = empty_wide();
        for (lane, &k) in kids.iter().enumerate() {
            let n = &nodes[k];
            for a in 0..3 {
                node.min[a][lane] = n.min[a];
                node.max[a][lane] = n.max[a];
            }
            node.meta[lane] = n.packed;
            node.child[lane] = if n.is_leaf() {
                n.first
            } else {
                let slot = wide.len();
                wide.push(empty_wide());
                work.push((k, slot, d + 1));
                node.meta[lane] = INNER << KIND_SHIFT;
                slot as u32
            };
        }
        wide[dst] = node;
    }
    (wide, depth)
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
