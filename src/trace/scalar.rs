//! The scalar single-ray path: the oracle that the packet engine is tested against.
//!
//! [`intersect`] and [`occluded`] traverse the BVH one ray at a time, nearer child first;
//! [`intersect_brute`] and [`occluded_brute`] test every primitive and are the oracle of the BVH.

use super::instance;
use super::sphere::{self, Sph};
use super::traverse::with_stack;
use super::triangle::{self, Tri};
use super::{Closest, Hit, Ray};
use crate::compile::{CompiledScene, Node, NodeKind};
use crate::simd::{max1, min1, safe_recip1, slab_axis1};
use crate::util::float::BOX_FAR_SCALE;

/// The entry distance of the ray into the node's box, if it enters within `[t_min, t_max]`.
#[inline(always)]
pub fn slab1(node: &Node, o: [f32; 3], inv: [f32; 3], t_min: f32, t_max: f32) -> Option<f32> {
    slab_box1(node.min, node.max, o, inv, t_min, t_max)
}

/// [`slab1`] of the box `[min, max]`: the slab test that every box test of the tree evaluates.
#[inline(always)]
pub fn slab_box1(
    min: [f32; 3],
    max: [f32; 3],
    o: [f32; 3],
    inv: [f32; 3],
    t_min: f32,
    t_max: f32,
) -> Option<f32> {
    let mut near = t_min;
    let mut far = t_max;
    for a in 0..3 {
        let t0 = (min[a] - o[a]) * inv[a];
        let t1 = (max[a] - o[a]) * inv[a];
        let (entry, exit) = slab_axis1(t0, t1);
        near = max1(entry, near);
        far = min1(exit, far);
    }
    (near <= far * BOX_FAR_SCALE).then_some(near)
}

/// Walks a binary tree nearer child first. `enter(node, t_max)` is the entry distance of the ray
/// into a node's box if it enters before `t_max`; `leaf(kind, t_max)` tests a leaf, lowers
/// `t_max` to its closest hit, and returns false to stop. The root's box is tested first; a
/// child set aside is visited only if its entry distance is still within `t_max`. `depth` is the
/// tree's depth (the stack holds one entry per level).
#[inline(always)]
pub(crate) fn walk(
    nodes: &[Node],
    depth: usize,
    t_max: &mut f32,
    enter: impl Fn(&Node, f32) -> Option<f32>,
    mut leaf: impl FnMut(NodeKind, &mut f32) -> bool,
) {
    if enter(&nodes[0], *t_max).is_none() {
        return;
    }
    with_stack(depth, |stack: &mut [(u32, f32)]| {
        let mut sp = 0;
        let mut current = 0u32;
        loop {
            match nodes[current as usize].kind() {
                NodeKind::Inner { left, .. } => {
                    let near_l = enter(&nodes[left as usize], *t_max);
                    let near_r = enter(&nodes[left as usize + 1], *t_max);
                    match (near_l, near_r) {
                        (Some(tl), Some(tr)) => {
                            let (first, second, t_second) =
                                if tr < tl { (left + 1, left, tl) } else { (left, left + 1, tr) };
                            stack[sp] = (second, t_second);
                            sp += 1;
                            current = first;
                            continue;
                        }
                        (Some(_), None) => {
                            current = left;
                            continue;
                        }
                        (None, Some(_)) => {
                            current = left + 1;
                            continue;
                        }
                        (None, None) => {}
                    }
                }
                kind => {
                    if !leaf(kind, t_max) {
                        return;
                    }
                }
            }
            // Next node from the stack whose box the ray enters before the current hit.
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                let (next, near) = stack[sp];
                if near <= *t_max * BOX_FAR_SCALE {
                    current = next;
                    break;
                }
            }
        }
    })
}

/// Closest hit of one ray.
pub fn intersect(scene: &CompiledScene, ray: &Ray) -> Hit {
    if !ray.is_valid() {
        return Hit::miss(ray.t_max);
    }
    let o = ray.origin.to_array();
    let d = ray.dir.to_array();
    let mut closest = Closest::for_ray(scene, ray);
    let inv = d.map(safe_recip1);
    let mut t_max = closest.t_far;
    let enter = |node: &Node, t_max: f32| slab1(node, o, inv, ray.t_min, t_max);
    walk(&scene.nodes, scene.bvh_depth, &mut t_max, enter, |kind, t_max| {
        match kind {
            NodeKind::Triangles { first, count } => {
                for i in first..first + count {
                    let tri = Tri::load(&scene.triangles, i as usize);
                    if let Some(h) = triangle::intersect1(&tri, o, d, ray.t_min, ray.t_max) {
                        closest.offer_triangle(scene, h, i);
                    }
                }
            }
            NodeKind::Instance { index } => instance::intersect(scene, index, ray, &mut closest),
            NodeKind::Spheres { first, count } => {
                let base = scene.triangle_count() as u32;
                for i in first..first + count {
                    let s = Sph::load(&scene.spheres, i as usize);
                    if let Some(t) = sphere::intersect1(&s, o, d, ray.t_min, ray.t_max) {
                        closest.offer(scene, t, t, base + i, 0.0, 0.0);
                    }
                }
            }
            NodeKind::Inner { .. } => unreachable!("leaves only"),
        }
        *t_max = closest.t_far;
        true
    });
    closest.hit
}

/// Whether anything lies on the ray within `(t_min, t_max)`.
pub fn occluded(scene: &CompiledScene, ray: &Ray) -> bool {
    if !ray.is_valid() {
        return false;
    }
    let o = ray.origin.to_array();
    let d = ray.dir.to_array();
    let inv = d.map(safe_recip1);
    let nodes = &scene.nodes;
    let mut stack: Vec<u32> = Vec::with_capacity(scene.bvh_depth + 1);
    stack.push(0);
    while let Some(i) = stack.pop() {
        let node = &nodes[i as usize];
        if slab1(node, o, inv, ray.t_min, ray.t_max).is_none() {
            continue;
        }
        match node.kind() {
            NodeKind::Inner { left, .. } => {
                stack.push(left + 1);
                stack.push(left);
            }
            NodeKind::Triangles { first, count } => {
                for i in first..first + count {
                    let tri = Tri::load(&scene.triangles, i as usize);
                    if triangle::intersect1(&tri, o, d, ray.t_min, ray.t_max).is_some() {
                        return true;
                    }
                }
            }
            NodeKind::Spheres { first, count } => {
                for i in first..first + count {
                    let s = Sph::load(&scene.spheres, i as usize);
                    if sphere::intersect1(&s, o, d, ray.t_min, ray.t_max).is_some() {
                        return true;
                    }
                }
            }
            NodeKind::Instance { index } => {
                if instance::occluded(scene, index, ray) {
                    return true;
                }
            }
        }
    }
    false
}

/// Triangle `i` (flattened or instanced) through the scene's accessor.
fn brute_tri(scene: &CompiledScene, i: usize) -> Tri {
    let [v0, v1, v2] = scene.triangle_vertices(i).map(|v| v.to_array());
    Tri { mode: scene.triangles.mode, v0, v1, v2 }
}

/// Closest hit by testing every primitive: the oracle of [`intersect`].
pub fn intersect_brute(scene: &CompiledScene, ray: &Ray) -> Hit {
    let mut hit = Hit::miss(ray.t_max);
    if !ray.is_valid() {
        return hit;
    }
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    for i in 0..scene.triangle_count() {
        let tri = brute_tri(scene, i);
        if let Some(h) = triangle::intersect1(&tri, o, d, ray.t_min, ray.t_max) {
            if hit.beaten_by(h.t, i as u32, scene) {
                hit = Hit { t: h.t, prim: i as u32, u: h.u, v: h.v };
            }
        }
    }
    let base = scene.triangle_count();
    for i in 0..scene.sphere_count() {
        let s = Sph::load(&scene.spheres, i);
        if let Some(t) = sphere::intersect1(&s, o, d, ray.t_min, ray.t_max) {
            let prim = (base + i) as u32;
            if hit.beaten_by(t, prim, scene) {
                hit = Hit { t, prim, u: 0.0, v: 0.0 };
            }
        }
    }
    hit
}

/// Any hit by testing every primitive: the oracle of [`occluded`].
pub fn occluded_brute(scene: &CompiledScene, ray: &Ray) -> bool {
    if !ray.is_valid() {
        return false;
    }
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    (0..scene.triangle_count())
        .any(|i| triangle::intersect1(&brute_tri(scene, i), o, d, ray.t_min, ray.t_max).is_some())
        || (0..scene.sphere_count())
            .any(|i| sphere::intersect1(&Sph::load(&scene.spheres, i), o, d, ray.t_min, ray.t_max).is_some())
}
