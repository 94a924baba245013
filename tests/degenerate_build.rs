//! The BVH build on degenerate input: many primitives with one centroid (copies of a face,
//! concentric spheres) are split by count, so the tree stays shallow with small leaves, every
//! primitive is in exactly one leaf, and traversal still equals brute force.

mod common;

use common::*;
use rt::compile::bvh::{self, NodeKind, SPLIT_LEAF};
use rt::compile::{CompiledScene, Node};
use rt::trace::scalar;

const HEADER: &str = "size 64 48\ncamera 0 0 4 0 0 0 0 1 0 45\npoint 1 1 3 1 1 1\ndiffuse .5 .5 .5\n";

/// Every leaf's size, and the primitives of all leaves (triangles, then spheres) in leaf order.
fn leaves(nodes: &[Node]) -> (Vec<u32>, usize) {
    let mut sizes = Vec::new();
    let mut total = 0;
    for n in nodes {
        if let NodeKind::Triangles { count, .. } | NodeKind::Spheres { count, .. } = n.kind() {
            // The root of an empty scene is a leaf of 0.
            sizes.push(count);
            total += count as usize;
        }
    }
    (sizes, total)
}

/// Depth at most twice that of a balanced tree of leaves of SPLIT_LEAF primitives, plus slack
/// for the few primitives around the groups.
fn assert_shallow_with_small_leaves(scene: &CompiledScene, what: &str) {
    let n = scene.primitive_count();
    let (sizes, total) = leaves(&scene.nodes);
    assert_eq!(total, n, "{what}: every primitive in one leaf");
    let biggest = *sizes.iter().max().expect("a leaf");
    assert!(biggest as usize <= SPLIT_LEAF, "{what}: a leaf of {biggest} primitives");
    let balanced = ((n as f64 / SPLIT_LEAF as f64).log2().ceil() as usize).max(1) + 1;
    let depth = bvh::depth(&scene.nodes);
    assert!(depth <= 2 * balanced + 8, "{what}: depth {depth} for {n} primitives (balanced: {balanced})");
    assert_eq!(depth, scene.bvh_depth);
}

fn assert_hits_equal_brute_force(scene: &CompiledScene, what: &str) {
    let rays = random_rays(scene, 64, 3);
    let mut hits = 0;
    for (i, ray) in rays.iter().enumerate() {
        let hit = scalar::intersect(scene, ray);
        assert_eq!(hit, scalar::intersect_brute(scene, ray), "{what}: ray {i}");
        assert_eq!(scalar::occluded(scene, ray), scalar::occluded_brute(scene, ray), "{what}: ray {i}");
        hits += hit.is_hit() as usize;
    }
    assert!(hits > 0, "{what}: no ray hit");
}

#[test]
fn copies_of_one_face_are_split_by_count() {
    let mut text = format!("{HEADER}vertex -1 -1 0\nvertex 1 -1 0\nvertex 0 1 0\n");
    text += &"tri 0 1 2\n".repeat(100_000);
    let scene = compile_text(&text);
    assert_eq!(scene.triangle_count(), 100_000);
    assert_shallow_with_small_leaves(&scene, "10^5 copies");
    assert_hits_equal_brute_force(&scene, "10^5 copies");
}

#[test]
fn groups_beside_ordinary_geometry() {
    // A grid of distinct triangles, 3000 copies of one of them, 2000 of another, concentric
    // spheres (one centroid, growing boxes) and groups just at the threshold, left to obvhs.
    let mut text = HEADER.to_string();
    let n = 40;
    for i in 0..=n {
        for j in 0..=n {
            text += &format!(
                "vertex {} {} 0\n",
                i as f32 / n as f32 * 2.0 - 1.0,
                j as f32 / n as f32 * 2.0 - 1.0
            );
        }
    }
    for i in 0..n {
        for j in 0..n {
            let a = i * (n + 1) + j;
            text += &format!("tri {a} {} {}\n", a + n + 1, a + 1);
        }
    }
    text += &"tri 0 41 1\n".repeat(3000);
    text += &"tri 100 141 101\n".repeat(2000);
    text += &"tri 200 241 201\n".repeat(rt::compile::bvh::COINCIDENT_GROUP - 1);
    for k in 1..=500 {
        text += &format!("sphere 0.3 0.2 -1 {}\n", k as f32 * 0.001);
    }
    let scene = compile_text(&text);
    assert_eq!(scene.triangle_count(), n * n + 3000 + 2000 + rt::compile::bvh::COINCIDENT_GROUP - 1);
    assert_eq!(scene.sphere_count(), 500);
    assert_shallow_with_small_leaves(&scene, "mixed");
    assert_hits_equal_brute_force(&scene, "mixed");
}
