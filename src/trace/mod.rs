//! Geometry only: rays in, compact hits out. The module map, from the oracle outwards:
//!
//! - [`scalar`]: one ray at a time through the binary BVH, the oracle every faster path is tested
//!   against, plus brute force over all primitives, the oracle of the oracle.
//! - [`reference`](mod@reference): the scalar path in `f64` on `f64` geometry, the reference that the error of
//!   `f32` itself is measured against (only for scenes compiled with it).
//! - [`triangle`] and [`sphere`]: the leaf kernels, scalar and 8-wide, with the same arithmetic
//!   (watertight and Möller–Trumbore triangles; spheres and ellipsoids as unit-sphere maps).
//! - [`packet`]: eight rays in SoA lanes ([`packet::Ray8`], [`packet::Hit8`]) with the per-packet
//!   shear of the watertight test.
//! - [`traverse`]: groups of packets through the 4-wide BVH (`intersect8` and `occluded8` are
//!   groups of one), each stack entry carrying the mask of the packets in play.
//! - [`wide`]: one ray at a time through the 4-wide BVH, for incoherent rays.
//! - [`stream`]: the tracer the renderer calls: a stream of rays packed as [`stream::Packing`]
//!   says (grouped, sorted, plain packets, or unpacked), traced by [`stream::Engine`], scattered
//!   back in order.
//!
//! [`Ray`] lives below the stages (`util::ray`), since the camera and the shader make rays too.

pub mod instance;
pub mod packet;
pub mod reference;
pub mod scalar;
pub mod sphere;
pub mod stream;
pub mod traverse;
pub mod triangle;
pub mod wide;

pub use crate::util::ray::Ray;

use crate::compile::{CompiledScene, NO_HIT, PrimId};

/// The closest hit of a ray: the smallest `t`, ties between primitives at the same distance
/// resolved by [`CompiledScene::wins_tie`], the same way whatever the traversal order and the
/// tree. Four 32-bit fields in this
/// order (`repr(C)`), so that a packet's hits store as rows.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Hit {
    pub t: f32,
    pub prim: PrimId,
    /// Barycentric coordinates of the hit on a triangle (weights of vertices 1 and 2); 0 on spheres.
    pub u: f32,
    pub v: f32,
}

impl Hit {
    /// No hit yet, with the ray's `t_max` as the distance to beat.
    #[inline]
    pub fn miss(t_max: f32) -> Hit {
        Hit { t: t_max, prim: NO_HIT, u: 0.0, v: 0.0 }
    }

    #[inline]
    pub fn is_hit(&self) -> bool {
        self.prim != NO_HIT
    }

    /// Whether a candidate at `t` on `prim` beats this hit: a smaller `t`, or the same `t` and
    /// `prim` first by the scene's tie rule ([`CompiledScene::wins_tie`]), which does not depend
    /// on the tree or on how primitives are numbered.
    #[inline(always)]
    pub fn beaten_by(&self, t: f32, prim: PrimId, scene: &CompiledScene) -> bool {
        t < self.t || (t == self.t && scene.wins_tie(prim, self.prim))
    }
}

/// A closest-hit traversal's state: the hit so far, and `t_far`, the distance beyond which the
/// traversal culls boxes: the far end of the interval the hit's exact distance lies in
/// ([`triangle::TriHit::t_far`]; a sphere's `t` itself, its rounding covered by the margin of
/// [`crate::util::float::BOX_FAR_SCALE`]), or the ray's `t_max` before any hit, plus the ray's
/// `pad` ([`culling_pad`]) in both cases.
///
/// Culling at the hit's `t` instead would make the closest hit depend on the order of visits.
/// A box may hold a primitive whose computed `t` is no greater than the hit's but whose box is
/// entered later. The hit's own error covers a primitive through the same point (an exact tie:
/// coincident copies, a shared edge). The pad covers a primitive whose own `t` is the less
/// accurate of the two: a large triangle seen from close by, whose computed `t` may lie below
/// its box by 10⁻⁴ of `t`.
#[derive(Clone, Copy, Debug)]
pub struct Closest {
    pub hit: Hit,
    pub t_far: f32,
    /// The ray's [`culling_pad`], added to every far end.
    pub pad: f32,
}

impl Closest {
    /// No hit yet, culling beyond `t_max + pad`.
    #[inline]
    pub fn miss(t_max: f32, pad: f32) -> Closest {
        Closest { hit: Hit::miss(t_max), t_far: t_max + pad, pad }
    }

    /// No hit yet for `ray`, with its [`culling_pad`].
    #[inline(always)]
    pub fn for_ray(scene: &CompiledScene, ray: &Ray) -> Closest {
        Closest::miss(ray.t_max, culling_pad(scene, ray.origin.to_array(), ray.dir.to_array()))
    }

    /// Takes the candidate at `t` (with far end `t_far`) on `prim` if it beats the hit so far
    /// ([`Hit::beaten_by`]).
    #[inline(always)]
    pub fn offer(&mut self, scene: &CompiledScene, t: f32, t_far: f32, prim: PrimId, u: f32, v: f32) {
        if self.hit.beaten_by(t, prim, scene) {
            self.hit = Hit { t, prim, u, v };
            self.t_far = t_far + self.pad;
        }
    }

    /// [`Closest::offer`] of a triangle's hit.
    #[inline(always)]
    pub fn offer_triangle(&mut self, scene: &CompiledScene, h: triangle::TriHit, prim: PrimId) {
        self.offer(scene, h.t, h.t_far, prim, h.u, h.v)
    }
}

/// [`culling_pad`] per unit of distance from the origin to the farthest corner of the scene's
/// box, over the largest component of the direction: 256 ε, 3·10⁻⁵. The watertight kernel's
/// bound on `t` is about `(6γ₃ + 3·δe/det) · max|z|`, with `max|z|` the largest distance of a
/// vertex along the dominant axis over `|d|∞`, at most that of the farthest corner; `δe/det` is
/// a few `γ₅` for triangles not seen edge-on. The pad covers the bound up to five times that.
pub const PAD_SCALE: f32 = 256.0 * f32::EPSILON;

/// A bound on the rounding error of the computed `t` of every triangle of `scene` not seen
/// edge-on, for the ray `(o, d)`: [`PAD_SCALE`] times the largest distance (∞-norm) from `o` to
/// a corner of the scene's box, over `|d|∞`. Infinite where the box is; the culling of that ray
/// is then off. The 8-wide traversal computes the same expression lane by lane.
#[inline(always)]
pub fn culling_pad(scene: &CompiledScene, o: [f32; 3], d: [f32; 3]) -> f32 {
    use crate::simd::max1;
    let root = &scene.nodes[0];
    let reach = |a: usize| max1((root.min[a] - o[a]).abs(), (root.max[a] - o[a]).abs());
    let r = max1(max1(reach(0), reach(1)), reach(2));
    let d = max1(max1(d[0].abs(), d[1].abs()), d[2].abs());
    PAD_SCALE * r / d
}
