//! Ray–sphere and ray–ellipsoid intersection, in a space where the primitive is the sphere of
//! radius `R` about the origin: `|L·(p − C)| = R` with `L` a linear map of unit determinant
//! (the identity for spheres, whatever their transform).
//!
//! The quadratic `a·t² − 2b·t + c = 0` (`a = |L·d|²`, `b = −L·(o − C)·L·d`,
//! `c = |L·(o − C)|² − R²`) is solved in the numerically stable form of Haines, Günther and
//! Akenine-Möller, "Precision Improvements for Ray/Sphere Intersection" (Ray Tracing Gems, ch. 7,
//! 2019): the discriminant from the closest-approach vector (no `b² − a·c` cancellation for
//! distant spheres) and the smaller root as `c / q` (no cancellation near `t = 0`). Since `L` is
//! linear, `t` there is the ray's own `t`. Spheres (`L = I`) skip the map, in every kernel alike.
//!
//! That form still loses `c` to cancellation when the origin is close to a large sphere
//! (`|L·(o − C)|² ≈ R²`): one unit above a sphere of radius 10⁶ the two terms agree to 12
//! digits, and `f32` keeps 7. Where `|c| < R²/16` the kernels therefore recompute `c` in `f64`
//! from the sphere's `f64` map and `|L·C|² − R²` (held exactly: see [`exact_c`]),
//! and take the discriminant as `b²/a − c`, which has no cancellation for such origins. Scalar
//! and 8-wide kernels evaluate the same expressions (the 8-wide one four lanes at a time in
//! `f64`), so they agree bit for bit.

use crate::compile::soa::{SphereExact, SphereSoa};
use crate::simd::{self, D4, F8, M8, V3x8, dot3, max1, min1};

/// Origins with `|c| < R² · NEAR` take the `f64` constant term and the near-origin discriminant.
pub const NEAR: f32 = 1.0 / 16.0;

/// A sphere as the kernels read it: centre `c`, map `m` (row major), radius `r`, and the same in
/// `f64` for origins close to the surface.
#[derive(Clone, Copy, Debug)]
pub struct Sph<'a> {
    pub c: [f32; 3],
    pub m: [[f32; 3]; 3],
    pub r: f32,
    /// `L` is the identity (every sphere, as opposed to an ellipsoid): the kernels skip it.
    pub identity: bool,
    pub exact: &'a SphereExact,
}

/// `|L·(o − C)|² − R²` in `f64`, rounded to `f32`: the constant term for origins near the surface,
/// as `|L·o|² − 2·L·o·L·C + k` with `k = |L·C|² − R²` exact, so that an origin near 0 (the
/// camera, in render space) loses nothing to the size of `C`.
#[inline(never)]
pub fn exact_c(e: &SphereExact, o: [f32; 3]) -> f32 {
    let q = e.m * glam::Vec3::from(o).as_dvec3();
    ((q.dot(q) - 2.0 * q.dot(e.lc)) + e.k) as f32
}

/// [`exact_c`] for eight origins, four lanes at a time in `f64`, with the same expressions in the
/// same order (so the same bits).
#[inline(always)]
pub fn exact_c8(e: &SphereExact, o: &V3x8) -> F8 {
    let (ox, oy, oz) = (o.x.to_array(), o.y.to_array(), o.z.to_array());
    let m = |r: usize, c: usize| D4::splat(e.m.col(c)[r]);
    let half = |lo: usize| {
        let wide = |a: &[f32; 8]| D4::from([a[lo], a[lo + 1], a[lo + 2], a[lo + 3]].map(f64::from));
        let (x, y, z) = (wide(&ox), wide(&oy), wide(&oz));
        let row = |r: usize| m(r, 0) * x + m(r, 1) * y + m(r, 2) * z;
        let (q0, q1, q2) = (row(0), row(1), row(2));
        let qq = q0 * q0 + q1 * q1 + q2 * q2;
        let ql = q0 * D4::splat(e.lc[0]) + q1 * D4::splat(e.lc[1]) + q2 * D4::splat(e.lc[2]);
        ((qq - D4::splat(2.0) * ql) + D4::splat(e.k)).to_array().map(|v| v as f32)
    };
    let (lo, hi) = (half(0), half(4));
    F8::from([lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]])
}

/// `t` of the nearest hit with `t_min < t < t_max`, if any.
#[inline(always)]
pub fn intersect1(s: &Sph, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<f32> {
    let m = &s.m;
    let p = [o[0] - s.c[0], o[1] - s.c[1], o[2] - s.c[2]];
    let (op, d) = if s.identity {
        (p, d)
    } else {
        ([dot3(m[0], p), dot3(m[1], p), dot3(m[2], p)], [dot3(m[0], d), dot3(m[1], d), dot3(m[2], d)])
    };
    let rr = s.r * s.r;
    let a = dot3(d, d);
    let b = -dot3(op, d);
    let k = b / a;
    let l = [op[0] + k * d[0], op[1] + k * d[1], op[2] + k * d[2]];
    let c = dot3(op, op) - rr;
    let near = c.abs() < rr * NEAR;
    let (c, disc) = if near {
        let c = exact_c(s.exact, o);
        (c, b * k - c)
    } else {
        (c, rr - dot3(l, l))
    };
    let q = b + (a * disc).sqrt().copysign(b);
    let (t0, t1) = (c / q, q / a);
    let (near, far) = (min1(t0, t1), max1(t0, t1));
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // also true for a NaN discriminant
    if !(disc >= 0.0) {
        return None;
    }
    if near > t_min && near < t_max {
        Some(near)
    } else if far > t_min && far < t_max {
        Some(far)
    } else {
        None
    }
}

/// Eight rays against one sphere: the lanes that hit within `(t_min, t_max)`, and their `t`.
#[inline(always)]
pub fn intersect8(s: &Sph, o: &V3x8, d: &V3x8, t_min: F8, t_max: F8) -> (M8, F8) {
    let p = o.sub(V3x8::splat(s.c));
    let (op, d) = if s.identity {
        (p, *d)
    } else {
        let m = &s.m;
        let (r0, r1, r2) = (V3x8::splat(m[0]), V3x8::splat(m[1]), V3x8::splat(m[2]));
        (
            V3x8 { x: r0.dot(p), y: r1.dot(p), z: r2.dot(p) },
            V3x8 { x: r0.dot(*d), y: r1.dot(*d), z: r2.dot(*d) },
        )
    };
    let rr = F8::splat(s.r * s.r);
    let a = d.dot(d);
    let b = -op.dot(d);
    let k = b / a;
    let l = V3x8 { x: op.x + k * d.x, y: op.y + k * d.y, z: op.z + k * d.z };
    let mut c = op.dot(op) - rr;
    let near = simd::lt(c.abs(), rr * F8::splat(NEAR));
    let mut disc = rr - l.dot(l);
    if simd::bits(near) != 0 {
        c = simd::select(near, exact_c8(s.exact, o), c);
        disc = simd::select(near, b * k - c, disc);
    }
    let q = b + ((a * disc).sqrt() | (b & F8::splat(-0.0)));
    let (t0, t1) = (c / q, q / a);
    let (near, far) = (simd::min(t0, t1), simd::max(t0, t1));
    let real = simd::ge(disc, F8::ZERO);
    let near_ok = simd::gt(near, t_min) & simd::lt(near, t_max);
    let far_ok = simd::gt(far, t_min) & simd::lt(far, t_max);
    let t = simd::select(near_ok, near, far);
    (real & (near_ok | far_ok), t)
}

impl<'a> Sph<'a> {
    /// Sphere `i` of the compiled arrays.
    #[inline(always)]
    pub fn load(soa: &'a SphereSoa, i: usize) -> Sph<'a> {
        let m = &soa.lin;
        let row = |r: usize| [m[r][0][i], m[r][1][i], m[r][2][i]];
        Sph {
            c: [soa.centre[0][i], soa.centre[1][i], soa.centre[2][i]],
            m: [row(0), row(1), row(2)],
            r: soa.radius[i],
            identity: soa.identity[i],
            exact: &soa.exact[i],
        }
    }
}
