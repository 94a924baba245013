//! [`CompiledScene::validate`]: the invariants of the two BVH layouts written in `bvh.rs` (the
//! binary tree and the 4-wide tree collapsed from it),
//! checked over a whole compiled scene, as obvhs's own `validate` does for its trees. Run after
//! every compile in debug builds (so in every test) and called by tests/oracle.rs on every scene.

use super::CompiledScene;
use super::bvh::{NodeKind, WIDTH};
use glam::Vec3;

impl CompiledScene {
    /// Checks the BVH: every binary node reachable from the root once, children in range, each
    /// child's box inside its parent's and the children ordered by centroid along the node's
    /// axis; leaves non-empty, within the primitive arrays, together covering every primitive
    /// exactly once, each triangle inside its leaf's box; the recorded depth; and the same of the
    /// 4-wide tree when it was built: each inner lane a wide node reached once, leaf lanes covering
    /// every primitive exactly once, each triangle inside its lane's box, the recorded wide depth.
    /// Returns the first broken invariant, naming the node.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_binary()?;
        self.validate_wide()
    }

    fn validate_binary(&self) -> Result<(), String> {
        let nodes = &self.nodes;
        if nodes.is_empty() {
            return Err("no root node".to_string());
        }
        if self.primitive_count() == 0 {
            return match nodes[0].kind() {
                NodeKind::Triangles { count: 0, .. } if nodes.len() == 1 => Ok(()),
                k => Err(format!("an empty scene's root is {k:?}, not one empty leaf")),
            };
        }
        let mut seen = vec![false; nodes.len()];
        let mut cover = Coverage::new(self);
        let mut depth = 0;
        let mut stack = vec![(0usize, 1usize)];
        let inside = |inner: &super::Node, outer: &super::Node| {
            (0..3).all(|a| inner.min[a] >= outer.min[a] && inner.max[a] <= outer.max[a])
        };
        while let Some((i, d)) = stack.pop() {
            let node = &nodes[i];
            if std::mem::replace(&mut seen[i], true) {
                return Err(format!("node {i} is reached twice"));
            }
            depth = depth.max(d);
            match node.kind() {
                NodeKind::Inner { left, axis } => {
                    let (l, r) = (left as usize, left as usize + 1);
                    if r >= nodes.len() {
                        return Err(format!("node {i}: children {l}, {r} beyond the {} nodes", nodes.len()));
                    }
                    if axis > 2 {
                        return Err(format!("node {i}: axis {axis}"));
                    }
                    for c in [l, r] {
                        if !inside(&nodes[c], node) {
                            return Err(format!("node {i}: child {c}'s box is not inside its own"));
                        }
                    }
                    let centre = |n: &super::Node| 0.5 * (n.min[axis as usize] + n.max[axis as usize]);
                    if centre(&nodes[l]) > centre(&nodes[r]) {
                        return Err(format!("node {i}: children not ordered by centroid along axis {axis}"));
                    }
                    stack.push((l, d + 1));
                    stack.push((r, d + 1));
                }
                leaf => {
                    let (lo, hi) = (Vec3::from(node.min), Vec3::from(node.max));
                    cover.leaf(leaf, lo, hi, &|| format!("leaf {i}"))?;
                }
            }
        }
        after_walk(&BINARY, &seen, &cover, depth, self.bvh_depth)
    }

    fn validate_wide(&self) -> Result<(), String> {
        let wide = &self.wide;
        if wide.is_empty() {
            // Left out by `CompileOptions::skip_wide_tree` (the scalar engine reads the binary tree).
            return if self.wide_depth == 0 { Ok(()) } else { Err("no wide root".to_string()) };
        }
        let mut wide_seen = vec![false; wide.len()];
        let mut cover = Coverage::new(self);
        let mut depth = 0;
        let mut stack = vec![(0usize, 1usize)];
        while let Some((i, d)) = stack.pop() {
            if std::mem::replace(&mut wide_seen[i], true) {
                return Err(format!("wide node {i} is reached twice"));
            }
            depth = depth.max(d);
            let w = &wide[i];
            for lane in (0..WIDTH).filter(|l| w.valid() & (1 << l) != 0) {
                match w.kind(lane) {
                    NodeKind::Inner { left, .. } if (left as usize) < wide.len() => {
                        stack.push((left as usize, d + 1))
                    }
                    NodeKind::Inner { left, .. } => {
                        return Err(format!(
                            "wide node {i} lane {lane}: child {left} beyond the {} wide nodes",
                            wide.len()
                        ));
                    }
                    leaf => {
                        let lo = Vec3::new(w.min[0][lane], w.min[1][lane], w.min[2][lane]);
                        let hi = Vec3::new(w.max[0][lane], w.max[1][lane], w.max[2][lane]);
                        cover.leaf(leaf, lo, hi, &|| format!("wide node {i} lane {lane}"))?;
                    }
                }
            }
        }
        after_walk(&WIDE, &wide_seen, &cover, depth, self.wide_depth)
    }
}

/// How errors name the parts of one tree.
struct Names {
    node: &'static str,
    /// What claims primitives: a leaf node, or a leaf lane of a wide node.
    leaf: &'static str,
    depth: &'static str,
}

const BINARY: Names = Names { node: "node", leaf: "leaf", depth: "depth" };
const WIDE: Names = Names { node: "wide node", leaf: "wide lane", depth: "wide depth" };

/// The checks after a walk of one tree from its root: every node reached (`seen`), every
/// primitive claimed (`cover`), and the depth found as recorded.
fn after_walk(
    names: &Names,
    seen: &[bool],
    cover: &Coverage,
    depth: usize,
    recorded: usize,
) -> Result<(), String> {
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(format!("{} {i} is not reachable from the root", names.node));
    }
    cover.complete(names.leaf)?;
    if depth != recorded {
        return Err(format!("{} {depth}, recorded as {recorded}", names.depth));
    }
    Ok(())
}

/// The primitives the leaves of one tree have claimed so far, for "every primitive exactly once".
struct Coverage<'a> {
    scene: &'a CompiledScene,
    triangles: Vec<bool>,
    spheres: Vec<bool>,
}

impl<'a> Coverage<'a> {
    fn new(scene: &'a CompiledScene) -> Self {
        Coverage {
            scene,
            triangles: vec![false; scene.triangle_count()],
            spheres: vec![false; scene.sphere_count()],
        }
    }

    /// Claims the primitives of leaf `kind`, whose box is `lo..hi`: a range within the arrays,
    /// empty only in an empty scene, no primitive claimed twice, each triangle inside the box.
    /// `at` names the leaf in the error.
    fn leaf(&mut self, kind: NodeKind, lo: Vec3, hi: Vec3, at: &dyn Fn() -> String) -> Result<(), String> {
        let any = self.triangles.len() + self.spheres.len() > 0;
        let (first, count, claimed, triangles) = match kind {
            NodeKind::Triangles { first, count } => (first, count, &mut self.triangles, true),
            NodeKind::Instance { index } => {
                let Some(inst) = self.scene.instances.list.get(index as usize) else {
                    return Err(format!("{}: instance {index} of {}", at(), self.scene.instances.list.len()));
                };
                let count = self.scene.instances.meshes[inst.mesh as usize].triangles.len() as u32;
                (inst.first, count, &mut self.triangles, true)
            }
            NodeKind::Spheres { first, count } => (first, count, &mut self.spheres, false),
            NodeKind::Inner { .. } => unreachable!("leaf() takes leaves"),
        };
        let range = first as usize..first as usize + count as usize;
        if range.end > claimed.len() || (count == 0 && any) {
            return Err(format!("{}: primitives {range:?} of {}", at(), claimed.len()));
        }
        for p in range {
            if std::mem::replace(&mut claimed[p], true) {
                return Err(format!("{}: primitive {p} is in two leaves", at()));
            }
            let outside = |v: &Vec3| v.cmplt(lo).any() || v.cmpgt(hi).any();
            if triangles && self.scene.triangle_vertices(p).iter().any(outside) {
                return Err(format!("{}: triangle {p} is not inside its box", at()));
            }
        }
        Ok(())
    }

    /// Whether every primitive was claimed; `place` names what should have claimed it.
    fn complete(&self, place: &str) -> Result<(), String> {
        if let Some(p) = self.triangles.iter().position(|s| !s) {
            return Err(format!("triangle {p} is in no {place}"));
        }
        if let Some(p) = self.spheres.iter().position(|s| !s) {
            return Err(format!("sphere {p} is in no {place}"));
        }
        Ok(())
    }
}
