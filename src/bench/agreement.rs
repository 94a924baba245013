//! Whether two engines answer a ray alike: the same hit or miss, primitive and distance, with
//! an allowance for ties on edges that two triangles share.

use crate::compile::CompiledScene;
use crate::trace::Hit;

/// One ray's answer: the closest hit's primitive and distance, or for any-hit rays whether
/// something was hit (`prim` 0, `t` 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Answer {
    pub hit: bool,
    pub prim: u32,
    pub t: f32,
}

impl Answer {
    pub fn from_hit(h: &Hit) -> Answer {
        Answer { hit: h.is_hit(), prim: h.prim, t: if h.is_hit() { h.t } else { 0.0 } }
    }

    pub fn blocked(b: bool) -> Answer {
        Answer { hit: b, prim: 0, t: 0.0 }
    }

    /// Same hit or miss, same primitive, `t` within `rel` relative.
    pub fn agrees(&self, o: &Answer, rel: f32) -> bool {
        self.hit == o.hit && (!self.hit || (self.prim == o.prim && self.same_t(o, rel)))
    }

    fn same_t(&self, o: &Answer, rel: f32) -> bool {
        (self.t - o.t).abs() <= rel * self.t.abs().max(o.t.abs())
    }

    /// [`Answer::agrees`], or both hit at the same `t` on two triangles that share an edge: a ray
    /// through the shared edge, where either answer is right and engines break the tie as they
    /// please.
    pub fn agrees_up_to_ties(&self, o: &Answer, rel: f32, scene: &CompiledScene) -> bool {
        self.agrees(o, rel)
            || (self.hit && o.hit && self.same_t(o, rel) && share_edge(scene, self.prim, o.prim))
    }
}

/// Whether primitives `a` and `b` are triangles with two vertices in common (to within a
/// millionth of the larger triangle's extent, since vertices are rebuilt as `v0 + e`).
pub fn share_edge(scene: &CompiledScene, a: u32, b: u32) -> bool {
    let n = scene.triangle_count() as u32;
    if a >= n || b >= n {
        return false;
    }
    let (va, vb) = (scene.triangles.vertices(a as usize), scene.triangles.vertices(b as usize));
    let extent = va.iter().chain(&vb).map(|v| v.abs().max_element()).fold(0.0f32, f32::max);
    let close = |p: glam::Vec3, q: glam::Vec3| (p - q).abs().max_element() <= 1e-6 * extent.max(1e-30);
    va.iter().filter(|p| vb.iter().any(|q| close(**p, *q))).count() >= 2
}
