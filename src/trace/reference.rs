//! The scalar oracle in double precision on double-precision geometry: the reference that the
//! error of `f32` itself is measured against (docs/accuracy.md).
//!
//! The same traversal as [`super::scalar`] (binary BVH, nearer child first, the smallest
//! `(t, prim)` pair wins) and the same tests, evaluated in `f64`: the watertight triangle test of
//! Woop, Benthin and Wald (JCGT 2013) with pbrt-v4's bound on the error of `t`, whatever
//! [`Intersection`](crate::compile::Intersection) the scene was compiled with, and the stable
//! sphere quadratic of Haines, Günther and Akenine-Möller (Ray Tracing Gems, ch. 7, 2019) with
//! the near-surface constant term of [`super::sphere`]. The geometry is that of
//! [`ReferenceGeometry`]: triangle vertices as the `f64` products of the composed `f64` transforms
//! (the `f32` arrays are these rounded once), spheres as [`SphereExact`]. The boxes of the `f32`
//! BVH are widened by one `f32` step on every side, which holds every `f64` vertex (each is within
//! half a step of its rounding).
//!
//! Rays are `f64` ([`DRay`], [`intersect_f64`], [`occluded_f64`]); [`intersect`] and [`occluded`]
//! take the renderer's `f32` rays and round the hit back, so that the renderer can run this engine
//! ([`super::stream::Engine::Reference`]): its secondary rays are still made in `f32` from these
//! hits, so an image measures the error of the `f32` intersection tests and geometry, not of the
//! shading. It needs a scene compiled with
//! [`Settings::reference`](crate::compile::Settings::reference), which compiles every `model`
//! flattened (no instance leaves: [`crate::compile::instance`]).

use super::{Hit, Ray};
use crate::compile::soa::{ReferenceGeometry, SphereExact};
use crate::compile::{CompiledScene, NO_HIT, Node, NodeKind, PrimId};
use crate::trace::sphere::NEAR;
use crate::util::float::gamma_f64 as gamma;
use glam::DVec3;

/// Why the reference engine meets no instance leaf.
const FLATTENED: &str = "a scene compiled for the reference engine has no instances";

/// A ray in `f64`: points `origin + t·dir` for `t_min < t < t_max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DRay {
    pub origin: DVec3,
    pub dir: DVec3,
    pub t_min: f64,
    pub t_max: f64,
}

impl From<&Ray> for DRay {
    fn from(r: &Ray) -> DRay {
        DRay {
            origin: r.origin.as_dvec3(),
            dir: r.dir.as_dvec3(),
            t_min: f64::from(r.t_min),
            t_max: f64::from(r.t_max),
        }
    }
}

/// The closest hit in `f64`; exact ties resolve by the scene's tie rule, as [`Hit`] does
/// ([`CompiledScene::wins_tie`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DHit {
    pub t: f64,
    pub prim: PrimId,
    /// Weights of vertices 1 and 2 on a triangle; 0 on spheres.
    pub u: f64,
    pub v: f64,
}

impl DHit {
    pub fn is_hit(&self) -> bool {
        self.prim != NO_HIT
    }

    fn beaten_by(&self, t: f64, prim: PrimId, scene: &CompiledScene) -> bool {
        t < self.t || (t == self.t && scene.wins_tie(prim, self.prim))
    }

    /// Rounded to the renderer's hit.
    pub fn to_hit(&self) -> Hit {
        Hit { t: self.t as f32, prim: self.prim, u: self.u as f32, v: self.v as f32 }
    }
}

/// Widens the far end of a slab interval: 2γ₃ of `f64` for the slab's own rounding, and room for
/// the few ulps of a triangle's `t` below the box's computed entry (see
/// [`crate::util::float::BOX_FAR_SCALE`], the same reasoning in `f32`).
const FAR_SCALE: f64 = 1.0 + 1.0 / (1u64 << 40) as f64;

fn reference(scene: &CompiledScene) -> &ReferenceGeometry {
    scene.reference.as_ref().expect("the reference engine needs a scene compiled with Settings::reference")
}

/// Entry distance into the node's box widened by one `f32` step, if within `[t_min, t_max]`.
#[inline]
fn slab(node: &Node, o: DVec3, inv: DVec3, t_min: f64, t_max: f64) -> Option<f64> {
    let (mut near, mut far) = (t_min, t_max);
    for a in 0..3 {
        let t0 = (f64::from(node.min[a].next_down()) - o[a]) * inv[a];
        let t1 = (f64::from(node.max[a].next_up()) - o[a]) * inv[a];
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    (near <= far * FAR_SCALE).then_some(near)
}

/// `1/d` with `|d|` raised to at least the smallest normal `f64`, so that no slab computes `0·∞`.
fn safe_inv(d: DVec3) -> DVec3 {
    d.map(|x| 1.0 / x.abs().max(f64::MIN_POSITIVE).copysign(x))
}

fn valid(r: &DRay) -> bool {
    r.origin.is_finite() && r.dir.is_finite() && r.dir != DVec3::ZERO && r.t_min < r.t_max
}

/// Closest hit of one `f64` ray.
pub fn intersect_f64(scene: &CompiledScene, ray: &DRay) -> DHit {
    let mut hit = DHit { t: ray.t_max, prim: NO_HIT, u: 0.0, v: 0.0 };
    if !valid(ray) {
        return hit;
    }
    let geometry = reference(scene);
    let (o, d) = (ray.origin, ray.dir);
    let inv = safe_inv(d);
    let nodes = &scene.nodes;
    let mut stack: Vec<(u32, f64)> = Vec::with_capacity(scene.bvh_depth + 1);
    if let Some(near) = slab(&nodes[0], o, inv, ray.t_min, hit.t) {
        stack.push((0, near));
    }
    while let Some((i, near)) = stack.pop() {
        if near > hit.t * FAR_SCALE {
            continue;
        }
        match nodes[i as usize].kind() {
            NodeKind::Inner { left, .. } => {
                let l = slab(&nodes[left as usize], o, inv, ray.t_min, hit.t);
                let r = slab(&nodes[left as usize + 1], o, inv, ray.t_min, hit.t);
                // The nearer child is pushed last, so it is visited first.
                match (l, r) {
                    (Some(tl), Some(tr)) if tr < tl => stack.extend([(left, tl), (left + 1, tr)]),
                    (Some(tl), Some(tr)) => stack.extend([(left + 1, tr), (left, tl)]),
                    (Some(tl), None) => stack.push((left, tl)),
                    (None, Some(tr)) => stack.push((left + 1, tr)),
                    (None, None) => {}
                }
            }
            NodeKind::Triangles { first, count } => {
                for i in first..first + count {
                    let tri = &geometry.triangles[i as usize];
                    if let Some((t, u, v)) = triangle(tri, o, d, ray.t_min, ray.t_max) {
                        if hit.beaten_by(t, i, scene) {
                            hit = DHit { t, prim: i, u, v };
                        }
                    }
                }
            }
            NodeKind::Instance { .. } => unreachable!("{FLATTENED}"),
            NodeKind::Spheres { first, count } => {
                let base = scene.triangle_count() as u32;
                for i in first..first + count {
                    let (e, identity) = sphere_of(scene, i as usize);
                    if let Some(t) = sphere(e, identity, o, d, ray.t_min, ray.t_max) {
                        if hit.beaten_by(t, base + i, scene) {
                            hit = DHit { t, prim: base + i, u: 0.0, v: 0.0 };
                        }
                    }
                }
            }
        }
    }
    hit
}

/// Whether anything lies on the `f64` ray within `(t_min, t_max)`.
pub fn occluded_f64(scene: &CompiledScene, ray: &DRay) -> bool {
    if !valid(ray) {
        return false;
    }
    let geometry = reference(scene);
    let (o, d) = (ray.origin, ray.dir);
    let inv = safe_inv(d);
    let nodes = &scene.nodes;
    let mut stack: Vec<u32> = Vec::with_capacity(scene.bvh_depth + 1);
    stack.push(0);
    while let Some(i) = stack.pop() {
        let node = &nodes[i as usize];
        if slab(node, o, inv, ray.t_min, ray.t_max).is_none() {
            continue;
        }
        match node.kind() {
            NodeKind::Inner { left, .. } => stack.extend([left + 1, left]),
            NodeKind::Triangles { first, count } => {
                let tris = &geometry.triangles[first as usize..(first + count) as usize];
                if tris.iter().any(|tri| triangle(tri, o, d, ray.t_min, ray.t_max).is_some()) {
                    return true;
                }
            }
            NodeKind::Instance { .. } => unreachable!("{FLATTENED}"),
            NodeKind::Spheres { first, count } => {
                for i in first..first + count {
                    let (e, identity) = sphere_of(scene, i as usize);
                    if sphere(e, identity, o, d, ray.t_min, ray.t_max).is_some() {
                        return true;
                    }
                }
            }
        }
    }
    false
}

/// Closest hit of a renderer's ray, traced in `f64` and rounded back.
pub fn intersect(scene: &CompiledScene, ray: &Ray) -> Hit {
    let hit = intersect_f64(scene, &DRay::from(ray));
    if hit.is_hit() { hit.to_hit() } else { Hit::miss(ray.t_max) }
}

/// Whether anything lies on a renderer's ray, traced in `f64`.
pub fn occluded(scene: &CompiledScene, ray: &Ray) -> bool {
    occluded_f64(scene, &DRay::from(ray))
}

fn sphere_of(scene: &CompiledScene, i: usize) -> (&SphereExact, bool) {
    (&scene.spheres.exact[i], scene.spheres.identity[i])
}

/// The watertight test in `f64`: `(t, u, v)` with `t_min < t < t_max`, `u`, `v` the weights of
/// vertices 1 and 2. Rejects `t` within its own rounding error of 0, as the `f32` test does.
fn triangle(tri: &[DVec3; 3], o: DVec3, d: DVec3, t_min: f64, t_max: f64) -> Option<(f64, f64, f64)> {
    let a = d.abs();
    let kz = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
    let sz = 1.0 / d[kz];
    let (sx, sy) = (d[kx] * sz, d[ky] * sz);
    // Translated to the origin, permuted, sheared so that the ray is +z.
    let [a, b, c] = tri.map(|v| v - o);
    let shear = |p: DVec3| (p[kx] - sx * p[kz], p[ky] - sy * p[kz]);
    let ((ax, ay), (bx, by), (cx, cy)) = (shear(a), shear(b), shear(c));
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    let (az, bz, cz) = (sz * a[kz], sz * b[kz], sz * c[kz]);
    let inv_det = 1.0 / det;
    let t = (u * az + v * bz + w * cz) * inv_det;
    // pbrt-v4's bound on the rounding error of t, as in the f32 kernel.
    let m3 = |x: f64, y: f64, z: f64| x.abs().max(y.abs()).max(z.abs());
    let (max_x, max_y, max_z) = (m3(ax, bx, cx), m3(ay, by, cy), m3(az, bz, cz));
    let raw_z = m3(a[kz], b[kz], c[kz]);
    let delta_x = gamma(5) * (max_x + sx.abs() * raw_z);
    let delta_y = gamma(5) * (max_y + sy.abs() * raw_z);
    let delta_z = gamma(3) * max_z;
    let delta_e = 2.0 * (gamma(2) * max_x * max_y + delta_y * max_x + delta_x * max_y);
    let inv = inv_det.abs();
    let (rel_e, rel_de) = (m3(u, v, w) * inv, delta_e * inv);
    let delta_t = 3.0 * (gamma(3) * max_z * rel_e + max_z * rel_de + delta_z * rel_e);
    (det != 0.0 && t > delta_t && t > t_min && t < t_max).then_some((t, v * inv_det, w * inv_det))
}

/// The sphere or ellipsoid `|L·(p − C)| = R` in `f64`: `t` of the nearest hit in `(t_min, t_max)`.
fn sphere(e: &SphereExact, identity: bool, o: DVec3, d: DVec3, t_min: f64, t_max: f64) -> Option<f64> {
    let p = o - e.c;
    let (op, d) = if identity { (p, d) } else { (e.m * p, e.m * d) };
    let rr = e.r * e.r;
    let a = d.dot(d);
    let b = -op.dot(d);
    let k = b / a;
    let l = op + k * d;
    let c = op.dot(op) - rr;
    let (c, disc) = if c.abs() < rr * f64::from(NEAR) {
        // Near the surface: |L·o|² − 2·L·o·L·C + (|L·C|² − R²), the last term exact.
        let q = e.m * o;
        let c = (q.dot(q) - 2.0 * q.dot(e.lc)) + e.k;
        (c, b * k - c)
    } else {
        (c, rr - l.dot(l))
    };
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // also true for a NaN discriminant
    if !(disc >= 0.0) {
        return None;
    }
    let q = b + (a * disc).sqrt().copysign(b);
    let (t0, t1) = (c / q, q / a);
    let (near, far) = (t0.min(t1), t0.max(t1));
    if near > t_min && near < t_max {
        Some(near)
    } else if far > t_min && far < t_max {
        Some(far)
    } else {
        None
    }
}
