//! Ray–triangle intersection, in two modes ([`Intersection`]):
//!
//! - **Watertight** (the default): Woop, Benthin and Wald, "Watertight Ray/Triangle
//!   Intersection", JCGT 2(1), 2013. The triangle is translated to the ray origin, the axes are
//!   permuted so that the ray's dominant axis `kz` is last, and the vertices are sheared so that
//!   the ray becomes the +z axis; the 2-D edge functions `U, V, W` of the sheared vertices decide
//!   the hit. Each edge function is computed from the two sheared vertices of its edge only, by
//!   the same expression whichever triangle it belongs to (reversed orientation gives the exact
//!   negation), so a ray through a shared edge or vertex of a mesh sees the same signs from both
//!   sides and cannot pass between them. An edge function that is exactly zero in `f32` is
//!   recomputed, with the other two, in `f64` (the products of two `f32` are exact there), as the
//!   paper describes.
//! - **Möller–Trumbore**: Möller and Trumbore, "Fast, minimum storage ray-triangle intersection",
//!   JGT 1997: one vertex and two edges, no precomputed plane. Fewer operations, but the
//!   barycentric tests of two triangles sharing an edge round differently, so rays can slip
//!   through shared edges. Its barycentrics carry an error in proportion to the edges, so on a
//!   sliver it can also report a hit for a ray that passes beside the triangle; such a candidate
//!   counts only if the ray enters the triangle's bounding box by its `t`
//!   (`enters_box_by1`), which makes the answer the same in every tree.
//!
//! Both are two-sided, and edges and vertices are inclusive. Each hit carries the far end of the
//! interval its exact distance lies in ([`TriHit::t_far`]): pbrt-v4's bound on the rounding of
//! `t` for the watertight test (Pharr, Jakob and Humphreys, "Physically Based Rendering", 4th
//! ed., section 6.8, "Robust Triangle Intersections"), and the analogous bound on the two triple
//! products of Möller–Trumbore.
//!
//! The scalar kernels ([`intersect1`]) and the 8-wide ones ([`intersect8`]: eight rays against
//! one triangle, with the packet's shear computed once per packet ([`Shear8`]) and the vertices
//! permuted by index when the active lanes share a dominant axis, by per-lane selects when not;
//! [`intersect_block8`]: one ray against the eight triangles of a block, permutation by index)
//! evaluate the same expressions in the same order, with no fused multiply-add, so they agree bit
//! for bit. The `f64` fallback runs lane by lane through the scalar code.

use super::packet::Ray8;
use crate::compile::soa::{BLOCK, TriangleBlock};
use crate::compile::{Intersection, TriangleSoa};
use crate::simd::{self, F8, M8, V3x8, bits, cross3, dot3, mask_from_bits, max1, min1, safe_recip1, sub3};
use crate::util::float::{BOX_FAR_SCALE, gamma};
use std::ops::Range;

/// A triangle as the kernels read it: its three vertices and the kernel to use.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    pub mode: Intersection,
    pub v0: [f32; 3],
    pub v1: [f32; 3],
    pub v2: [f32; 3],
}

impl Tri {
    /// Triangle `i` of the compiled arrays.
    #[inline(always)]
    pub fn load(soa: &TriangleSoa, i: usize) -> Tri {
        let [v0, v1, v2] = soa.vertices(i).map(|v| v.to_array());
        Tri { mode: soa.mode, v0, v1, v2 }
    }
}

/// A ray's hit on a triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    /// The distance, in units of the ray's direction.
    pub t: f32,
    /// The weights of vertices 1 and 2.
    pub u: f32,
    pub v: f32,
    /// The far end of the interval the exact hit lies in: `t` plus the kernel's bound on the
    /// rounding error of `t`, at most the ray's `t_max` ([`far_end`]). The closest-hit
    /// traversals cull boxes entered beyond it rather than beyond `t`, so that a primitive
    /// through the same point, whose computed `t` may equal this one, is never culled, and which
    /// of the two wins does not depend on the order of visits.
    pub t_far: f32,
}

/// `t + err`, or `t_max` where that is no nearer (or the bound is not a number): the far end of
/// a hit's interval ([`TriHit::t_far`]).
#[inline(always)]
pub fn far_end(t: f32, err: f32, t_max: f32) -> f32 {
    let far = t + err;
    if far < t_max { far } else { t_max }
}

/// [`far_end`] of eight lanes.
#[inline(always)]
fn far_end8(t: F8, err: F8, t_max: F8) -> F8 {
    let far = t + err;
    simd::select(simd::lt(far, t_max), far, t_max)
}

/// The hit of ray `(o, d)` with `t_min < t < t_max`, if any.
#[inline(always)]
pub fn intersect1(tri: &Tri, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
    match tri.mode {
        Intersection::Watertight => watertight1(tri, o, d, t_min, t_max),
        Intersection::MollerTrumbore => moller_trumbore1(tri, o, d, t_min, t_max),
    }
}

/// The triangles of one BVH leaf: made once per leaf visit, shared by every packet that enters
/// the leaf.
#[derive(Clone, Copy)]
pub struct Leaf<'a> {
    /// Index of the leaf's first triangle in the arrays.
    pub first: usize,
    len: usize,
    /// Every block of the arrays (triangle `i` is lane `i % BLOCK` of block `i / BLOCK`).
    blocks: &'a [TriangleBlock],
    mode: Intersection,
}

impl<'a> Leaf<'a> {
    #[inline(always)]
    pub fn new(tris: &'a TriangleSoa, range: Range<usize>) -> Leaf<'a> {
        debug_assert!(range.end <= tris.len());
        Leaf { first: range.start, len: range.len(), blocks: tris.blocks(), mode: tris.mode }
    }

    #[inline(always)]
    pub fn len(&self) -> usize {
        self.len
    }

    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The rows of the block that holds triangle `first + j`, and its lane there.
    #[inline(always)]
    fn rows(&self, j: usize) -> (&'a [[f32; BLOCK]; 9], usize) {
        let i = self.first + j;
        (&self.blocks[i / BLOCK].rows, i % BLOCK)
    }

    /// Triangle `j` of the leaf.
    #[inline(always)]
    fn tri(&self, j: usize) -> Tri {
        let (rows, lane) = self.rows(j);
        let at = |v: usize| [rows[3 * v][lane], rows[3 * v + 1][lane], rows[3 * v + 2][lane]];
        Tri { mode: self.mode, v0: at(0), v1: at(1), v2: at(2) }
    }
}

/// Eight rays against the triangles of a leaf, in order: for each triangle `i` (index in the
/// arrays) that some lane of `active` hits within its `(t_min, t_max)`,
/// `on_hit(i, lanes, t, u, v, t_far)` (the fields of [`TriHit`], meaningful on `lanes` only)
/// returns the lanes to test against the next triangles; none left ends the loop.
#[inline(always)]
pub fn intersect8(
    leaf: &Leaf,
    ray: &Ray8,
    active: u32,
    on_hit: impl FnMut(usize, M8, F8, F8, F8, F8) -> u32,
) {
    match (leaf.mode, ray.shear.uniform) {
        // Every active lane has the same axes: the leaf's arrays are permuted, not the lanes.
        (Intersection::Watertight, 0) => watertight_leaf8::<0>(leaf, ray, active, on_hit),
        (Intersection::Watertight, 1) => watertight_leaf8::<1>(leaf, ray, active, on_hit),
        (Intersection::Watertight, 2) => watertight_leaf8::<2>(leaf, ray, active, on_hit),
        (Intersection::Watertight, _) => {
            let sh = &ray.shear;
            let (zx, zy) = sh.masks();
            let o = permute(zx, zy, &ray.origin);
            leaf8(
                leaf,
                active,
                on_hit,
                #[inline(always)]
                |j, active| {
                    let tri = leaf.tri(j);
                    let vertex = |v: [f32; 3]| sh.shear(o, permute(zx, zy, &V3x8::splat(v)));
                    let (a, b, c) = (vertex(tri.v0), vertex(tri.v1), vertex(tri.v2));
                    watertight_tail8(active, a, b, c, sh.s, ray.t_min, ray.t_max)
                },
            )
        }
        (Intersection::MollerTrumbore, _) => leaf8(
            leaf,
            active,
            on_hit,
            #[inline(always)]
            |j, active| {
                let tri = leaf.tri(j);
                let (hit, t, u, v, t_far) = moller_trumbore8(&tri, ray);
                (hit & mask_from_bits(active), t, u, v, t_far)
            },
        ),
    }
}

/// The watertight leaf loop for packets whose active lanes all have dominant axis `KZ`.
#[inline(always)]
fn watertight_leaf8<const KZ: usize>(
    leaf: &Leaf,
    ray: &Ray8,
    active: u32,
    on_hit: impl FnMut(usize, M8, F8, F8, F8, F8) -> u32,
) {
    let sh = &ray.shear;
    let (kx, ky) = ((KZ + 1) % 3, (KZ + 2) % 3);
    let o = [ray.origin.x, ray.origin.y, ray.origin.z];
    let o = [o[kx], o[ky], o[KZ]];
    leaf8(
        leaf,
        active,
        on_hit,
        #[inline(always)]
        |j, active| {
            let (rows, lane) = leaf.rows(j);
            let vertex = |v: usize| {
                let r = &rows[3 * v..3 * v + 3];
                sh.shear(o, [r[kx][lane], r[ky][lane], r[KZ][lane]].map(F8::splat))
            };
            let (a, b, c) = (vertex(0), vertex(1), vertex(2));
            watertight_tail8(active, a, b, c, sh.s, ray.t_min, ray.t_max)
        },
    )
}

/// The loop over a leaf: `test(j, active)` gives the hits of triangle `j` among `active`. The
/// callers' `test` closures are `#[inline(always)]`: left out of line, a closure is one function
/// that both ISA copies of a traversal call, compiled for x86-64-v3 (`per_isa!`).
#[inline(always)]
fn leaf8(
    leaf: &Leaf,
    mut active: u32,
    mut on_hit: impl FnMut(usize, M8, F8, F8, F8, F8) -> u32,
    test: impl Fn(usize, u32) -> (M8, F8, F8, F8, F8),
) {
    for j in 0..leaf.len() {
        let (hit, t, u, v, t_far) = test(j, active);
        if bits(hit) != 0 {
            active = on_hit(leaf.first + j, hit, t, u, v, t_far);
            if active == 0 {
                return;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Möller–Trumbore

#[inline(always)]
fn moller_trumbore1(tri: &Tri, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
    let e1 = sub3(tri.v1, tri.v0);
    let e2 = sub3(tri.v2, tri.v0);
    let p = cross3(d, e2);
    let det = dot3(e1, p);
    let inv_det = 1.0 / det;
    let s = sub3(o, tri.v0);
    let u = dot3(s, p) * inv_det;
    let q = cross3(s, e1);
    let v = dot3(d, q) * inv_det;
    let t = dot3(e2, q) * inv_det;
    // A zero determinant makes every quantity below ±inf or NaN, and every test fails.
    let inside = u >= 0.0 && v >= 0.0 && u + v <= 1.0;
    if !(inside && det != 0.0 && t > t_min && t < t_max && enters_box_by1(tri, o, d, t_min, t)) {
        return None;
    }
    let err = G9 * (abs_triple(e2, s, e1) + t.abs() * abs_triple(e1, d, e2)) * inv_det.abs();
    Some(TriHit { t, u, v, t_far: far_end(t, err, t_max) })
}

/// Whether the ray `(o, d)` enters the bounding box of `tri` within `[t_min, t]`, by the slab
/// test of the tree's boxes ([`super::scalar::slab_box1`] with `t` for `t_max`): the condition
/// on a Möller–Trumbore candidate at `t`.
///
/// A traversal tests a box with a culling distance no nearer than `t` while a hit at `t` could
/// still be the answer: the far end of a closer or equal hit found so far plus the ray's pad, or
/// `t_max`. Every box of a one-level tree that holds the triangle holds its bounding box, and
/// the slab test, whose roundings are monotone, passes for a larger box and a larger distance
/// whenever it passes for the smaller. So a candidate that passes here is reached in every
/// such tree, one that fails is taken in none, and the closest hit and the any hit are brute
/// force's whatever the tree (an instance's mesh tree boxes the triangle in object space, where
/// this argument does not reach; `tests/instancing.rs` measures that the instanced answers are
/// the flattened ones). Without it, a candidate that a rounding error of the barycentrics puts
/// beside a sliver was culled by trees with a tight box around the sliver and taken by others.
#[inline(always)]
fn enters_box_by1(tri: &Tri, o: [f32; 3], d: [f32; 3], t_min: f32, t: f32) -> bool {
    let lo = std::array::from_fn(|a| min1(min1(tri.v0[a], tri.v1[a]), tri.v2[a]));
    let hi = std::array::from_fn(|a| max1(max1(tri.v0[a], tri.v1[a]), tri.v2[a]));
    super::scalar::slab_box1(lo, hi, o, d.map(safe_recip1), t_min, t).is_some()
}

/// [`enters_box_by1`] of eight lanes, with the same expressions: lane `i` tests the box of
/// `v0, v1, v2` of lane `i` (one triangle splatted, or eight), with `inv` the direction's
/// [`simd::safe_recip`].
#[inline(always)]
fn enters_box_by8(v: [&V3x8; 3], o: &V3x8, inv: &V3x8, t_min: F8, t: F8) -> M8 {
    let axis = |c: fn(&V3x8) -> F8, near: F8, far: F8| {
        let lo = simd::min(simd::min(c(v[0]), c(v[1])), c(v[2]));
        let hi = simd::max(simd::max(c(v[0]), c(v[1])), c(v[2]));
        let inv = c(inv);
        let (entry, exit) = simd::slab_axis((lo - c(o)) * inv, (hi - c(o)) * inv);
        (simd::max(entry, near), simd::min(exit, far))
    };
    let (near, far) = axis(|p| p.x, t_min, t);
    let (near, far) = axis(|p| p.y, near, far);
    let (near, far) = axis(|p| p.z, near, far);
    simd::le(near, far * F8::splat(BOX_FAR_SCALE))
}

/// `Σ |a_i|·(|b_j|·|c_k| + |b_k|·|c_j|)` over the cyclic `(i, j, k)`: the triple product
/// `a·(b × c)` with every term made positive, which bounds the rounding error of the computed
/// product (times γₙ for its n roundings, those of its rounded inputs included).
#[inline(always)]
fn abs_triple(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> f32 {
    let [a, b, c] = [a, b, c].map(|x| x.map(f32::abs));
    a[0] * (b[1] * c[2] + b[2] * c[1])
        + a[1] * (b[2] * c[0] + b[0] * c[2])
        + a[2] * (b[0] * c[1] + b[1] * c[0])
}

/// [`abs_triple`] of eight lanes, with the same expression.
#[inline(always)]
fn abs_triple8(a: &V3x8, b: &V3x8, c: &V3x8) -> F8 {
    let [a, b, c] = [a, b, c].map(|x| [x.x.abs(), x.y.abs(), x.z.abs()]);
    a[0] * (b[1] * c[2] + b[2] * c[1])
        + a[1] * (b[2] * c[0] + b[0] * c[2])
        + a[2] * (b[0] * c[1] + b[1] * c[0])
}

#[inline(always)]
fn moller_trumbore8(tri: &Tri, ray: &Ray8) -> (M8, F8, F8, F8, F8) {
    let e1 = V3x8::splat(sub3(tri.v1, tri.v0));
    let e2 = V3x8::splat(sub3(tri.v2, tri.v0));
    let v = [tri.v0, tri.v1, tri.v2].map(V3x8::splat);
    mt8(&v, e1, e2, (&ray.origin, &ray.dir, || ray.inv_dir), ray.t_min, ray.t_max)
}

/// The 8-wide Möller–Trumbore expressions, for splatted or loaded triangles alike: vertices
/// `vs`, edges `e1 = v1 − v0` and `e2 = v2 − v0`; the ray's origin, direction, and
/// [`simd::safe_recip`] of the direction when a candidate needs it.
#[inline(always)]
fn mt8(
    vs: &[V3x8; 3],
    e1: V3x8,
    e2: V3x8,
    ray: (&V3x8, &V3x8, impl FnOnce() -> V3x8),
    t_min: F8,
    t_max: F8,
) -> (M8, F8, F8, F8, F8) {
    let (o, d, inv) = ray;
    let v0 = vs[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    let inv_det = F8::ONE / det;
    let s = o.sub(v0);
    let u = s.dot(p) * inv_det;
    let q = s.cross(e1);
    let v = d.dot(q) * inv_det;
    let t = e2.dot(q) * inv_det;
    let zero = F8::ZERO;
    let inside = simd::ge(u, zero) & simd::ge(v, zero) & simd::le(u + v, F8::ONE);
    let hit = inside & !simd::eq(det, zero) & simd::gt(t, t_min) & simd::lt(t, t_max);
    if bits(hit) == 0 {
        return (hit, t, u, v, t_max);
    }
    let hit = hit & enters_box_by8([&vs[0], &vs[1], &vs[2]], o, &inv(), t_min, t);
    if bits(hit) == 0 {
        return (hit, t, u, v, t_max);
    }
    // The bound of `moller_trumbore1`, with the same expression.
    let err =
        F8::splat(G9) * (abs_triple8(&e2, &s, &e1) + t.abs() * abs_triple8(&e1, d, &e2)) * inv_det.abs();
    (hit, t, u, v, far_end8(t, err, t_max))
}

// ---------------------------------------------------------------------------------------------
// Watertight

/// The ray's dominant axis: x on ties with y or z, then y on a tie with z.
#[inline(always)]
pub fn dominant_axis(d: [f32; 3]) -> usize {
    let a = d.map(f32::abs);
    if a[0] >= a[1] && a[0] >= a[2] {
        0
    } else if a[1] >= a[2] {
        1
    } else {
        2
    }
}

/// The per-ray constants of the watertight test: axes `kx, ky, kz` (`kz` dominant,
/// `kx = kz + 1`, `ky = kz + 2`, mod 3; the paper's swap of `kx` and `ky` for negative `d[kz]`
/// only preserves the winding, and these kernels are two-sided) and the shear
/// `Sz = 1/d[kz]`, `Sx = d[kx]·Sz`, `Sy = d[ky]·Sz` (one division; the paper divides three times,
/// which is no more watertight, since every triangle sees the same shear either way).
#[derive(Clone, Copy, Debug)]
pub struct Shear {
    pub k: [usize; 3],
    pub s: [f32; 3],
}

impl Shear {
    #[inline(always)]
    pub fn new(d: [f32; 3]) -> Shear {
        let kz = dominant_axis(d);
        let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
        let sz = 1.0 / d[kz];
        Shear { k: [kx, ky, kz], s: [d[kx] * sz, d[ky] * sz, sz] }
    }
}

/// [`Shear`] for the eight rays of a packet, computed once per packet: the per-lane dominant axis
/// (`kz` is x where `zx`, y where `zy`, else z) and the shear. When every active lane has the same `kz`, `uniform` names it and the kernel permutes
/// the vertices by index instead of by per-lane selects.
#[derive(Clone, Copy, Debug)]
pub struct Shear8 {
    /// The lanes whose `kz` is x, and those whose `kz` is y, as bits.
    zx: u8,
    zy: u8,
    /// The `kz` of every active lane, or [`MIXED`].
    uniform: u8,
    s: [F8; 3],
}

/// [`Shear8::uniform`] when the active lanes do not share a dominant axis.
const MIXED: u8 = 3;

impl Shear8 {
    /// The constants of directions `d`; only the lanes of `active` decide `uniform`.
    #[inline(always)]
    pub fn new(d: &V3x8, active: u32) -> Shear8 {
        // The scalar tie rule of `dominant_axis`.
        let (adx, ady, adz) = (d.x.abs(), d.y.abs(), d.z.abs());
        let zx = simd::ge(adx, ady) & simd::ge(adx, adz);
        let zy = !zx & simd::ge(ady, adz);
        let (on_x, on_y) = (bits(zx) & active, bits(zy) & active);
        let uniform = match () {
            _ if on_x == active => 0,
            _ if on_y == active => 1,
            _ if on_x | on_y == 0 => 2,
            _ => MIXED,
        };
        let [dx, dy, dz] = permute(zx, zy, d);
        let sz = F8::ONE / dz;
        Shear8 { zx: bits(zx) as u8, zy: bits(zy) as u8, uniform, s: [dx * sz, dy * sz, sz] }
    }

    /// The per-lane axis masks.
    #[inline(always)]
    fn masks(&self) -> (M8, M8) {
        (mask_from_bits(self.zx as u32), mask_from_bits(self.zy as u32))
    }

    /// A vertex `p` translated to the origin `o` and sheared, both already permuted to
    /// `(kx, ky, kz)`.
    #[inline(always)]
    fn shear(&self, [ox, oy, oz]: [F8; 3], [px, py, pz]: [F8; 3]) -> [F8; 3] {
        let [sx, sy, _] = self.s;
        let (px, py, pz) = (px - ox, py - oy, pz - oz);
        [px - sx * pz, py - sy * pz, pz]
    }
}

/// The three edge functions from the sheared 2-D vertices, recomputed in `f64` when one of them
/// is exactly zero.
#[inline(always)]
fn edges1(ax: f32, ay: f32, bx: f32, by: f32, cx: f32, cy: f32) -> (f32, f32, f32) {
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 { edges_f64(ax, ay, bx, by, cx, cy) } else { (u, v, w) }
}

/// The edge functions in double precision: each product of two `f32` is exact, so the sign of
/// each difference is exact.
#[inline(never)]
#[cold]
pub fn edges_f64(ax: f32, ay: f32, bx: f32, by: f32, cx: f32, cy: f32) -> (f32, f32, f32) {
    let [ax, ay, bx, by, cx, cy] = [ax, ay, bx, by, cx, cy].map(f64::from);
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    (u as f32, v as f32, w as f32)
}

#[inline(always)]
fn watertight1(tri: &Tri, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
    let sh = Shear::new(d);
    let [kx, ky, kz] = sh.k;
    let [sx, sy, sz] = sh.s;
    let a = sub3(tri.v0, o);
    let b = sub3(tri.v1, o);
    let c = sub3(tri.v2, o);
    let ax = a[kx] - sx * a[kz];
    let ay = a[ky] - sy * a[kz];
    let bx = b[kx] - sx * b[kz];
    let by = b[ky] - sy * b[kz];
    let cx = c[kx] - sx * c[kz];
    let cy = c[ky] - sy * c[kz];
    let (u, v, w) = edges1(ax, ay, bx, by, cx, cy);
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    let (az, bz, cz) = (sz * a[kz], sz * b[kz], sz * c[kz]);
    let t_scaled = u * az + v * bz + w * cz;
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    // pbrt-v4's bound on the rounding error of t: a hit closer than that may be the surface the
    // ray leaves, so it is rejected (the ray origin is offset past the hit point's own error).
    // In pbrt-v4's form, but with the shear's error in length units (|Sx|·|z| rather than the
    // scaled z, so that the bound does not depend on the length of d) and each term divided by the
    // determinant before it is multiplied by z (so that it cannot overflow for tiny directions).
    let m3 = |x: f32, y: f32, z: f32| max1(max1(x.abs(), y.abs()), z.abs());
    let (max_x, max_y, max_z) = (m3(ax, bx, cx), m3(ay, by, cy), m3(az, bz, cz));
    let raw_z = m3(a[kz], b[kz], c[kz]);
    let delta_x = G5 * (max_x + sx.abs() * raw_z);
    let delta_y = G5 * (max_y + sy.abs() * raw_z);
    let delta_z = G3 * max_z;
    let delta_e = 2.0 * (G2 * max_x * max_y + delta_y * max_x + delta_x * max_y);
    let inv = inv_det.abs();
    let (rel_e, rel_de) = (m3(u, v, w) * inv, delta_e * inv);
    let delta_t = 3.0 * (G3 * max_z * rel_e + max_z * rel_de + delta_z * rel_e);
    (det != 0.0 && t > delta_t && t > t_min && t < t_max).then(|| TriHit {
        t,
        u: v * inv_det,
        v: w * inv_det,
        t_far: far_end(t, delta_t, t_max),
    })
}

const G2: f32 = gamma(2);
const G3: f32 = gamma(3);
const G5: f32 = gamma(5);
/// The Möller–Trumbore bound's: each product of [`abs_triple`] carries the rounding of its
/// three rounded inputs (the edges and `o − v0` are differences), of two products, a difference
/// and a three-term sum, with one to spare.
const G9: f32 = gamma(9);

/// The lanes of `inside` whose edge functions are not all inside or all outside: some edge
/// negative and some positive.
#[inline(always)]
fn straddling(u: F8, v: F8, w: F8, inside: u32) -> u32 {
    let zero = F8::ZERO;
    let mixed = (simd::lt(u, zero) | simd::lt(v, zero) | simd::lt(w, zero))
        & (simd::gt(u, zero) | simd::gt(v, zero) | simd::gt(w, zero));
    bits(mixed) & inside
}

/// The edge functions in `f32`, and the lanes of `valid` inside all three, with
/// [`edges1`]'s `f64` fallback for the lanes that have an edge exactly zero. Only lanes inside by
/// the `f32` signs need it: a nonzero `f32` edge has the exact sign (rounding is monotone, so
/// `fl(a·b) − fl(c·d)` is zero or of the sign of `a·b − c·d`), so a lane with edges of both signs
/// is outside whatever its zero edge becomes. Each lane's edges, where it is inside, are those
/// of [`edges1`].
#[inline(always)]
fn edges8(valid: u32, [ax, ay, bx, by, cx, cy]: [F8; 6]) -> (F8, F8, F8, u32) {
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let inside = valid & !straddling(u, v, w, valid);
    if inside == 0 {
        return (u, v, w, 0);
    }
    let zero = F8::ZERO;
    let mut lanes = bits(simd::eq(u, zero) | simd::eq(v, zero) | simd::eq(w, zero)) & inside;
    if lanes == 0 {
        return (u, v, w, inside);
    }
    let (u, v, w) = edges8_fallback(&mut lanes, [ax, ay, bx, by, cx, cy], (u, v, w));
    (u, v, w, inside & !straddling(u, v, w, inside))
}

#[inline(never)]
#[cold]
fn edges8_fallback(lanes: &mut u32, p: [F8; 6], (u, v, w): (F8, F8, F8)) -> (F8, F8, F8) {
    let p = p.map(|x| x.to_array());
    let (mut u, mut v, mut w) = (u.to_array(), v.to_array(), w.to_array());
    while *lanes != 0 {
        let l = lanes.trailing_zeros() as usize;
        *lanes &= *lanes - 1;
        (u[l], v[l], w[l]) = edges_f64(p[0][l], p[1][l], p[2][l], p[3][l], p[4][l], p[5][l]);
    }
    (F8::new(u), F8::new(v), F8::new(w))
}

/// The watertight test after the shear, on sheared 2-D vertices and the `kz` components of the
/// translated vertices: shared by both 8-wide kernels. Only lanes in `valid` can hit (and only
/// those inside by the `f32` signs get the `f64` fallback, [`edges8`]); the error bound on `t` is
/// computed only when one of them passes every other test.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn watertight_tail8(
    valid: u32,
    [ax, ay, az]: [F8; 3],
    [bx, by, bz]: [F8; 3],
    [cx, cy, cz]: [F8; 3],
    [sx, sy, sz]: [F8; 3],
    t_min: F8,
    t_max: F8,
) -> (M8, F8, F8, F8, F8) {
    let (u, v, w, inside) = edges8(valid, [ax, ay, bx, by, cx, cy]);
    let zero = F8::ZERO;
    // Most tests end here: no valid lane inside the edges.
    if inside == 0 {
        return (zero, zero, zero, zero, zero);
    }
    let det = u + v + w;
    let (raw_az, raw_bz, raw_cz) = (az, bz, cz);
    let (az, bz, cz) = (sz * az, sz * bz, sz * cz);
    let t_scaled = u * az + v * bz + w * cz;
    let inv_det = F8::ONE / det;
    let t = t_scaled * inv_det;
    let hit = mask_from_bits(inside) & !simd::eq(det, zero) & simd::gt(t, t_min) & simd::lt(t, t_max);
    if bits(hit) == 0 {
        return (zero, zero, zero, zero, zero);
    }
    let m3 = |x: F8, y: F8, z: F8| simd::max(simd::max(x.abs(), y.abs()), z.abs());
    let (max_x, max_y, max_z) = (m3(ax, bx, cx), m3(ay, by, cy), m3(az, bz, cz));
    let raw_z = m3(raw_az, raw_bz, raw_cz);
    let (g2, g3, g5) = (F8::splat(G2), F8::splat(G3), F8::splat(G5));
    let delta_x = g5 * (max_x + sx.abs() * raw_z);
    let delta_y = g5 * (max_y + sy.abs() * raw_z);
    let delta_z = g3 * max_z;
    let delta_e = F8::splat(2.0) * (g2 * max_x * max_y + delta_y * max_x + delta_x * max_y);
    let inv = inv_det.abs();
    let (rel_e, rel_de) = (m3(u, v, w) * inv, delta_e * inv);
    let delta_t = F8::splat(3.0) * (g3 * max_z * rel_e + max_z * rel_de + delta_z * rel_e);
    (hit & simd::gt(t, delta_t), t, v * inv_det, w * inv_det, far_end8(t, delta_t, t_max))
}

/// `(x, y, z)` of `p` permuted per lane to `(kx, ky, kz)`: `kz` is x where `zx`, y where `zy`,
/// else z.
#[inline(always)]
fn permute(zx: M8, zy: M8, p: &V3x8) -> [F8; 3] {
    let pz = simd::select(zx, p.x, simd::select(zy, p.y, p.z));
    let px = simd::select(zx, p.y, simd::select(zy, p.z, p.x));
    let py = simd::select(zx, p.z, simd::select(zy, p.x, p.y));
    [px, py, pz]
}

// ---------------------------------------------------------------------------------------------
// One ray against up to eight triangles

/// One ray as [`intersect_block8`] tests it against up to eight triangles at once: its terms
/// splatted once per ray rather than once per leaf.
#[derive(Clone, Copy, Debug)]
pub struct Ray1x8 {
    mode: Intersection,
    /// Watertight: the shear's dominant axis `kz` ([`Shear`]; `kx`, `ky` follow from it).
    kz: usize,
    /// Watertight: `o` permuted to `kx, ky, kz`, and the shear constants; Möller–Trumbore: `o`
    /// and `d`.
    o: [F8; 3],
    s: [F8; 3],
    t_min: F8,
    t_max: F8,
}

impl Ray1x8 {
    #[inline(always)]
    pub fn new(mode: Intersection, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Ray1x8 {
        let (kz, o, s) = match mode {
            Intersection::MollerTrumbore => (2, o.map(F8::splat), d.map(F8::splat)),
            Intersection::Watertight => {
                let sh = Shear::new(d);
                let [kx, ky, kz] = sh.k;
                (kz, [o[kx], o[ky], o[kz]].map(F8::splat), sh.s.map(F8::splat))
            }
        };
        Ray1x8 { mode, kz, o, s, t_min: F8::splat(t_min), t_max: F8::splat(t_max) }
    }

    /// Lane `lane` of a packet (an active one), with the lane's shear taken from the packet's:
    /// [`Shear8`] computes each lane's axes and constants by the expressions of [`Shear::new`],
    /// so the result equals [`Ray1x8::new`] of the lane's ray without its division.
    #[inline(always)]
    pub fn from_lane(mode: Intersection, ray: &Ray8, lane: usize) -> Ray1x8 {
        let at = |v: F8| F8::splat(v.as_array()[lane]);
        let o = [ray.origin.x, ray.origin.y, ray.origin.z];
        let (kz, o, s) = match mode {
            Intersection::MollerTrumbore => (2, o.map(at), [ray.dir.x, ray.dir.y, ray.dir.z].map(at)),
            Intersection::Watertight => {
                let sh = &ray.shear;
                let kz = match (sh.zx >> lane & 1, sh.zy >> lane & 1) {
                    (1, _) => 0,
                    (_, 1) => 1,
                    _ => 2,
                };
                let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
                (kz, [o[kx], o[ky], o[kz]].map(at), sh.s.map(at))
            }
        };
        Ray1x8 { mode, kz, o, s, t_min: at(ray.t_min), t_max: at(ray.t_max) }
    }
}

/// The blocks that triangles `range` lie in: for each, the index of its lane 0, the block, and
/// the lanes of `range` in it as bits. A leaf of up to [`BLOCK`] triangles lies in one block or
/// straddles two.
#[inline(always)]
pub fn leaf_blocks(
    tris: &TriangleSoa,
    range: Range<usize>,
) -> impl Iterator<Item = (usize, &TriangleBlock, u32)> {
    let lanes_below = |n: usize| (1u32 << n.min(BLOCK)) - 1;
    let (start, end) = (range.start, range.end);
    let blocks = if start < end { start / BLOCK..end.div_ceil(BLOCK) } else { 0..0 };
    blocks.map(move |b| {
        let base = b * BLOCK;
        let lanes = lanes_below(end - base) & !lanes_below(start.saturating_sub(base));
        (base, &tris.blocks()[b], lanes)
    })
}

/// [`intersect_block8`]'s watertight test for a ray whose dominant axis is `KZ`.
#[inline(always)]
fn watertight_block8<const KZ: usize>(
    block: &TriangleBlock,
    lanes: u32,
    ray: &Ray1x8,
) -> (M8, F8, F8, F8, F8) {
    let (kx, ky) = ((KZ + 1) % 3, (KZ + 2) % 3);
    let [sx, sy, _] = ray.s;
    let shear = |v: usize| {
        let px = F8::new(block.rows[3 * v + kx]) - ray.o[0];
        let py = F8::new(block.rows[3 * v + ky]) - ray.o[1];
        let pz = F8::new(block.rows[3 * v + KZ]) - ray.o[2];
        [px - sx * pz, py - sy * pz, pz]
    };
    watertight_tail8(lanes, shear(0), shear(1), shear(2), ray.s, ray.t_min, ray.t_max)
}

/// One ray against the triangles of `lanes` (bits) in one block: the lanes that hit within
/// `(t_min, t_max)` as bits, and their `t, u, v, t_far` ([`TriHit`]). Each lane evaluates exactly the expressions of
/// [`intersect1`].
#[inline(always)]
pub fn intersect_block8(block: &TriangleBlock, lanes: u32, ray: &Ray1x8) -> (u32, F8, F8, F8, F8) {
    let row = |r: usize| F8::new(block.rows[r]);
    let (hit, t, u, v, t_far) = match ray.mode {
        Intersection::MollerTrumbore => {
            let ld = |v: usize| V3x8 { x: row(3 * v), y: row(3 * v + 1), z: row(3 * v + 2) };
            let (v0, v1, v2) = (ld(0), ld(1), ld(2));
            let [ox, oy, oz] = ray.o;
            let [dx, dy, dz] = ray.s;
            let (o, d) = (V3x8 { x: ox, y: oy, z: oz }, V3x8 { x: dx, y: dy, z: dz });
            let inv = || V3x8 { x: simd::safe_recip(dx), y: simd::safe_recip(dy), z: simd::safe_recip(dz) };
            mt8(&[v0, v1, v2], v1.sub(v0), v2.sub(v0), (&o, &d, inv), ray.t_min, ray.t_max)
        }
        // The ray is shared by all lanes: the rows are read in its axes' order, by a copy of
        // the test per dominant axis, so that every row's index is a constant.
        Intersection::Watertight => match ray.kz {
            0 => watertight_block8::<0>(block, lanes, ray),
            1 => watertight_block8::<1>(block, lanes, ray),
            _ => watertight_block8::<2>(block, lanes, ray),
        },
    };
    (bits(hit) & lanes, t, u, v, t_far)
}
