//! Packet traversal of the BVH: eight rays visit a node together when any of them enters it
//! (Wald, Slusallek, Benthin and Wagner, "Interactive Rendering with Coherent Ray Tracing",
//! EG 2001), children ordered by the direction of the first active ray.
//!
//! Every lane computes exactly what the scalar path computes for its ray, so the results agree
//! with [`super::scalar`] bit for bit; only the order of visits differs, and [`Hit::beaten_by`]
//! makes the closest hit independent of that order.

use super::packet::{Hit8, Ray8};
use super::scalar::BOX_FAR_SCALE;
use super::sphere::{self, Sph};
use super::triangle::{self, Tri};
use crate::compile::{CompiledScene, Node, NodeKind};
use crate::simd::{self, F8, I8, M8, bits, mask_from_bits};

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

/// Runs `f` with a traversal stack deep enough for the scene's BVH.
#[inline(always)]
fn with_stack<R>(depth: usize, f: impl FnOnce(&mut [u32]) -> R) -> R {
    const INLINE: usize = 128;
    if depth + 2 <= INLINE {
        f(&mut [0u32; INLINE])
    } else {
        f(&mut vec![0u32; depth + 2])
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
    with_stack(scene.bvh_depth, |stack| {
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
                    for i in first..first + count {
                        let tri = Tri::load(&scene.triangles, i as usize);
                        let (h, t, u, v) =
                            triangle::intersect8(&tri, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                        accept(&mut hit, h & m, t, I8::splat(i as i32), u, v);
                    }
                }
                NodeKind::Spheres { first, count } => {
                    for i in first..first + count {
                        let s = Sph::load(&scene.spheres, i as usize);
                        let (h, t) =
                            sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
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
    with_stack(scene.bvh_depth, |stack| {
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
                    for i in first..first + count {
                        let tri = Tri::load(&scene.triangles, i as usize);
                        let (h, ..) =
                            triangle::intersect8(&tri, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
                        blocked |= bits(h & m);
                        if blocked == ray.active {
                            return;
                        }
                    }
                }
                NodeKind::Spheres { first, count } => {
                    for i in first..first + count {
                        let s = Sph::load(&scene.spheres, i as usize);
                        let (h, _) =
                            sphere::intersect8(&s, &ray.origin, &ray.dir, ray.t_min, ray.t_max);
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
