//! Ray–triangle intersection after Möller and Trumbore, "Fast, minimum storage ray-triangle
//! intersection", JGT 1997: one vertex and two edges per triangle, no precomputed plane.
//!
//! The scalar and the 8-wide kernel evaluate the same expressions in the same order, so they agree
//! bit for bit. Edges and vertices are inclusive (`u ≥ 0`, `v ≥ 0`, `u + v ≤ 1`): a ray through a
//! shared edge hits at least one of the two triangles.

use crate::simd::{self, F8, M8, V3x8, cross3, dot3, sub3};

/// A triangle as the kernels read it: vertex 0 and edges `e1 = v1 - v0`, `e2 = v2 - v0`.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    pub v0: [f32; 3],
    pub e1: [f32; 3],
    pub e2: [f32; 3],
}

/// `(t, u, v)` of the hit of ray `(o, d)` with `t_min < t < t_max`, if any.
#[inline(always)]
pub fn intersect1(tri: &Tri, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
    let p = cross3(d, tri.e2);
    let det = dot3(tri.e1, p);
    let inv_det = 1.0 / det;
    let s = sub3(o, tri.v0);
    let u = dot3(s, p) * inv_det;
    let q = cross3(s, tri.e1);
    let v = dot3(d, q) * inv_det;
    let t = dot3(tri.e2, q) * inv_det;
    // A zero determinant makes every quantity below ±inf or NaN, and every test fails.
    let inside = u >= 0.0 && v >= 0.0 && u + v <= 1.0;
    (inside && det != 0.0 && t > t_min && t < t_max).then_some((t, u, v))
}

/// Eight rays against one triangle: the lanes that hit within their `(t_min, t_max)`, with `t, u, v`.
#[inline(always)]
pub fn intersect8(tri: &Tri, o: &V3x8, d: &V3x8, t_min: F8, t_max: F8) -> (M8, F8, F8, F8) {
    let e1 = V3x8::splat(tri.e1);
    let e2 = V3x8::splat(tri.e2);
    let p = d.cross(e2);
    let det = e1.dot(p);
    let inv_det = F8::ONE / det;
    let s = o.sub(V3x8::splat(tri.v0));
    let u = s.dot(p) * inv_det;
    let q = s.cross(e1);
    let v = d.dot(q) * inv_det;
    let t = e2.dot(q) * inv_det;
    let zero = F8::ZERO;
    let inside = simd::ge(u, zero) & simd::ge(v, zero) & simd::le(u + v, F8::ONE);
    let hit = inside & !simd::eq(det, zero) & simd::gt(t, t_min) & simd::lt(t, t_max);
    (hit, t, u, v)
}

impl Tri {
    /// Triangle `i` of the compiled arrays.
    #[inline(always)]
    pub fn load(soa: &crate::compile::TriangleSoa, i: usize) -> Tri {
        let at = |a: &[Vec<f32>; 3]| [a[0][i], a[1][i], a[2][i]];
        Tri { v0: at(&soa.v0), e1: at(&soa.e1), e2: at(&soa.e2) }
    }
}
