//! Ray–sphere and ray–ellipsoid intersection in the space where the primitive is the unit sphere.
//!
//! The quadratic is solved in the numerically stable form of Haines, Günther and Akenine-Möller,
//! "Precision Improvements for Ray/Sphere Intersection" (Ray Tracing Gems, ch. 7, 2019): the
//! discriminant from the closest-approach vector (no `b² − 4ac` cancellation for distant or huge
//! spheres) and the smaller root as `c / q` (no cancellation near `t = 0`). Since the map to the
//! unit sphere is affine, `t` in that space is the world-space `t` of the ray.

use crate::simd::{self, F8, M8, V3x8, dot3, max1, min1};

/// A sphere as the kernels read it: the 3×4 affine map `unit_from_world`, row major.
#[derive(Clone, Copy, Debug)]
pub struct Sph {
    pub m: [[f32; 4]; 3],
}

/// `t` of the nearest hit with `t_min < t < t_max`, if any.
#[inline(always)]
pub fn intersect1(s: &Sph, o: [f32; 3], d: [f32; 3], t_min: f32, t_max: f32) -> Option<f32> {
    let m = &s.m;
    let row = |r: usize| [m[r][0], m[r][1], m[r][2]];
    let o = [dot3(row(0), o) + m[0][3], dot3(row(1), o) + m[1][3], dot3(row(2), o) + m[2][3]];
    let d = [dot3(row(0), d), dot3(row(1), d), dot3(row(2), d)];
    let a = dot3(d, d);
    let b = -dot3(o, d);
    let k = b / a;
    let l = [o[0] + k * d[0], o[1] + k * d[1], o[2] + k * d[2]];
    let disc = 1.0 - dot3(l, l);
    let c = dot3(o, o) - 1.0;
    let q = b + (a * disc).sqrt().copysign(b);
    let (t0, t1) = (c / q, q / a);
    let (near, far) = (min1(t0, t1), max1(t0, t1));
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
    let m = &s.m;
    let row = |r: usize| V3x8::splat([m[r][0], m[r][1], m[r][2]]);
    let (r0, r1, r2) = (row(0), row(1), row(2));
    let o = V3x8 {
        x: r0.dot(*o) + F8::splat(m[0][3]),
        y: r1.dot(*o) + F8::splat(m[1][3]),
        z: r2.dot(*o) + F8::splat(m[2][3]),
    };
    let d = V3x8 { x: r0.dot(*d), y: r1.dot(*d), z: r2.dot(*d) };
    let a = d.dot(d);
    let b = -o.dot(d);
    let k = b / a;
    let l = V3x8 { x: o.x + k * d.x, y: o.y + k * d.y, z: o.z + k * d.z };
    let disc = F8::ONE - l.dot(l);
    let c = o.dot(o) - F8::ONE;
    let q = b + ((a * disc).sqrt() | (b & F8::splat(-0.0)));
    let (t0, t1) = (c / q, q / a);
    let (near, far) = (simd::min(t0, t1), simd::max(t0, t1));
    let real = simd::ge(disc, F8::ZERO);
    let near_ok = simd::gt(near, t_min) & simd::lt(near, t_max);
    let far_ok = simd::gt(far, t_min) & simd::lt(far, t_max);
    let t = simd::select(near_ok, near, far);
    (real & (near_ok | far_ok), t)
}

impl Sph {
    /// Sphere `i` of the compiled arrays.
    #[inline(always)]
    pub fn load(soa: &crate::compile::SphereSoa, i: usize) -> Sph {
        let u = &soa.unit_from_world;
        let row = |r: usize| [u[r][0][i], u[r][1][i], u[r][2][i], u[r][3][i]];
        Sph { m: [row(0), row(1), row(2)] }
    }
}
