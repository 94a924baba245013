//! One ray through one instance leaf ([`crate::compile::instance`]): the ray is mapped into the
//! instance's object space for culling only, the mesh's tree is traversed nearer child first
//! with its boxes widened by the ray's pad, and each triangle of a leaf is placed in render
//! space and tested against the render-space ray with the kernels of the flattened scene, so the
//! hit is the one the flattened scene gives. The scalar oracle calls [`intersect`] and
//! [`occluded`], which walk the mesh's binary tree and test one placed triangle at a time as the
//! oracle does; single rays of the 4-wide tree and each lane of a packet call [`intersect_wide`]
//! and [`occluded_wide`], which walk the mesh's 4-wide tree with the flattened scene's
//! single-ray traversal ([`super::wide`]), place a leaf's triangles into one block of eight and
//! run the 8-wide kernel of the flattened leaves (the same answer per lane, bit for bit).

use super::triangle::{self, Ray1x8, Tri, intersect_block8};
use super::wide::{self, WideRay};
use super::{Closest, Ray, scalar};
use crate::compile::instance::{Instance, ObjectRay};
use crate::compile::soa::{BLOCK, TriangleBlock};
use crate::compile::{CompiledScene, Node, NodeKind};
use crate::simd::{max1, min1, slab_axis1};
use crate::util::float::BOX_FAR_SCALE;

/// The entry distance of the object-space ray into the node's box widened by `ray.pad`, if it
/// enters within `[t_min, t_max]`.
#[inline(always)]
fn slab_padded(node: &Node, ray: &ObjectRay, t_min: f32, t_max: f32) -> Option<f32> {
    let mut near = t_min;
    let mut far = t_max;
    for a in 0..3 {
        let t0 = (node.min[a] - ray.pad - ray.o[a]) * ray.inv[a];
        let t1 = (node.max[a] + ray.pad - ray.o[a]) * ray.inv[a];
        let (entry, exit) = slab_axis1(t0, t1);
        near = max1(entry, near);
        far = min1(exit, far);
    }
    (near <= far * BOX_FAR_SCALE).then_some(near)
}

/// Visits the leaves of instance `index`'s mesh that `ray` may hit before `*t_max`, nearer child
/// first through its binary tree (the scalar oracle's walk, [`scalar::walk`]); `leaf(first,
/// count, t_max)` tests mesh triangles `first..first + count` and returns false to stop. `ray`
/// must be valid.
#[inline(always)]
fn traverse(
    scene: &CompiledScene,
    index: u32,
    ray: &Ray,
    t_max: &mut f32,
    mut leaf: impl FnMut(usize, usize, &mut f32) -> bool,
) {
    let inst = &scene.instances.list[index as usize];
    let mesh = &scene.instances.meshes[inst.mesh as usize];
    let oray = inst.object_ray(ray.origin.to_array(), ray.dir.to_array());
    let enter = |node: &Node, t_max: f32| slab_padded(node, &oray, ray.t_min, t_max);
    scalar::walk(&mesh.nodes, mesh.depth, t_max, enter, |kind, t_max| {
        let (first, count) = mesh_leaf(kind);
        leaf(first, count, t_max)
    });
}

/// The placed triangle `j` of instance `index`'s mesh, as the kernels read it.
#[inline(always)]
fn placed(scene: &CompiledScene, index: u32, j: usize) -> Tri {
    let inst = &scene.instances.list[index as usize];
    let [v0, v1, v2] = scene.instances.vertices(inst, j).map(|v| v.to_array());
    Tri { mode: scene.triangles.mode, v0, v1, v2 }
}

/// The closest of `closest` and the hits of `ray` on instance `index` (boxes culled beyond
/// `closest.t_far`). `ray` must be valid.
pub fn intersect(scene: &CompiledScene, index: u32, ray: &Ray, closest: &mut Closest) {
    let first = scene.instances.list[index as usize].first;
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    let mut t_max = closest.t_far;
    traverse(scene, index, ray, &mut t_max, |start, count, t_max| {
        for j in start..start + count {
            let tri = placed(scene, index, j);
            if let Some(h) = triangle::intersect1(&tri, o, d, ray.t_min, ray.t_max) {
                closest.offer_triangle(scene, h, first + j as u32);
            }
        }
        *t_max = closest.t_far;
        true
    });
}

/// Whether `ray` hits instance `index` within `(t_min, t_max)`. `ray` must be valid.
pub fn occluded(scene: &CompiledScene, index: u32, ray: &Ray) -> bool {
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    let mut t_max = ray.t_max;
    let mut blocked = false;
    traverse(scene, index, ray, &mut t_max, |start, count, _| {
        blocked = (start..start + count)
            .any(|j| triangle::intersect1(&placed(scene, index, j), o, d, ray.t_min, ray.t_max).is_some());
        !blocked
    });
    blocked
}

/// Mesh triangles `start..end` (at most [`BLOCK`]) of `inst` placed in render space, as one block
/// for the 8-wide kernel, each vertex placed as [`CompiledScene::triangle_vertices`] places it;
/// the lanes past `end - start` hold placed zeros (and are masked off by the caller).
#[inline(always)]
fn placed_block(scene: &CompiledScene, inst: &Instance, start: usize, end: usize) -> TriangleBlock {
    debug_assert!(end - start <= BLOCK);
    let blocks = scene.instances.meshes[inst.mesh as usize].triangles.blocks();
    // The leaf's object-space rows, lane by lane (a leaf need not start on a block).
    let mut rows = [[0.0f32; BLOCK]; 9];
    for (lane, j) in (start..end).enumerate() {
        let from = &blocks[j / BLOCK].rows;
        for (row, src) in rows.iter_mut().zip(from) {
            row[lane] = src[j % BLOCK];
        }
    }
    let mut block = TriangleBlock::default();
    for v in 0..3 {
        let corner = [rows[3 * v], rows[3 * v + 1], rows[3 * v + 2]];
        block.rows[3 * v..3 * v + 3].copy_from_slice(&inst.placement.place8(&corner));
    }
    block
}

/// The blocks of the placed triangles of mesh leaf `start..start + count`, with their first mesh
/// triangle and lane mask.
#[inline(always)]
fn placed_blocks(
    scene: &CompiledScene,
    inst: &Instance,
    start: usize,
    count: usize,
) -> impl Iterator<Item = (usize, TriangleBlock, u32)> {
    let end = start + count;
    (start..end).step_by(BLOCK).map(move |s| {
        let e = (s + BLOCK).min(end);
        (s, placed_block(scene, inst, s, e), (1u32 << (e - s)) - 1)
    })
}

/// [`intersect`] through the mesh's 4-wide tree with the 8-wide kernel: the same hit, bit for
/// bit.
pub fn intersect_wide(scene: &CompiledScene, index: u32, ray: &Ray, closest: &mut Closest) {
    let inst = &scene.instances.list[index as usize];
    if scene.instances.culling
        && inst.sphere_missed(ray.origin.to_array(), ray.dir.to_array(), ray.t_min, closest.t_far)
    {
        return;
    }
    let mesh = &scene.instances.meshes[inst.mesh as usize];
    let r8 =
        Ray1x8::new(scene.triangles.mode, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max);
    let wray = WideRay::padded(&inst.object_ray(ray.origin.to_array(), ray.dir.to_array()), ray.t_min);
    let mut t_max = closest.t_far;
    wide::traverse(&mesh.wide, mesh.wide_depth, 0, &wray, &mut t_max, |kind, t_max| {
        let (start, count) = mesh_leaf(kind);
        for (s, block, lanes) in placed_blocks(scene, inst, start, count) {
            let found = intersect_block8(&block, lanes, &r8);
            wide::offer_block(scene, found, inst.first + s as u32, closest);
        }
        *t_max = closest.t_far;
        true
    });
}

/// [`occluded`] through the mesh's 4-wide tree with the 8-wide kernel.
pub fn occluded_wide(scene: &CompiledScene, index: u32, ray: &Ray) -> bool {
    let inst = &scene.instances.list[index as usize];
    if scene.instances.culling
        && inst.sphere_missed(ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max)
    {
        return false;
    }
    let mesh = &scene.instances.meshes[inst.mesh as usize];
    let r8 =
        Ray1x8::new(scene.triangles.mode, ray.origin.to_array(), ray.dir.to_array(), ray.t_min, ray.t_max);
    let wray = WideRay::padded(&inst.object_ray(ray.origin.to_array(), ray.dir.to_array()), ray.t_min);
    let mut t_max = ray.t_max;
    let mut blocked = false;
    wide::traverse(&mesh.wide, mesh.wide_depth, 0, &wray, &mut t_max, |kind, _| {
        let (start, count) = mesh_leaf(kind);
        blocked = placed_blocks(scene, inst, start, count)
            .any(|(_, block, lanes)| intersect_block8(&block, lanes, &r8).0 != 0);
        !blocked
    });
    blocked
}

/// The mesh triangles of a leaf of a mesh's tree.
#[inline(always)]
fn mesh_leaf(kind: NodeKind) -> (usize, usize) {
    match kind {
        NodeKind::Triangles { first, count } => (first as usize, count as usize),
        kind => unreachable!("a mesh's tree holds triangles only, not {kind:?}"),
    }
}
