//! Whether two engines answer a ray alike: the same hit or miss, primitive and distance, with
//! an allowance for ties on edges that two triangles share; and each engine's agreement with the
//! reference engine over a ray set.

use super::engine::{BenchEngine, Engines, run_once};
use super::rays::RaySet;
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
    let (va, vb) = (scene.triangle_vertices(a as usize), scene.triangle_vertices(b as usize));
    let extent = va.iter().chain(&vb).map(|v| v.abs().max_element()).fold(0.0f32, f32::max);
    let close = |p: glam::Vec3, q: glam::Vec3| (p - q).abs().max_element() <= 1e-6 * extent.max(1e-30);
    va.iter().filter(|p| vb.iter().any(|q| close(**p, *q))).count() >= 2
}

/// Each engine's agreement with the reference engine over `set`: the fraction of rays that
/// agree up to shared-edge ties, and the strict fraction. The reference is Embree's single-ray
/// path when measured, else rt's scalar oracle. Every ray on which an engine disagrees is
/// written to `dump` (write errors ignored); fails only when a thread cannot be started.
pub fn against_reference(
    engines: &Engines<'_>,
    set: &RaySet,
    scene: &CompiledScene,
    threads: usize,
    mut dump: Option<&mut dyn std::io::Write>,
) -> std::io::Result<Vec<(f64, f64)>> {
    let rays = set.len();
    let reference_engine =
        engines.iter().position(|(e, _)| *e == BenchEngine::Embree1).unwrap_or_else(|| {
            engines.iter().position(|(e, _)| *e == BenchEngine::RtScalar).expect("scalar engine")
        });
    let (_, reference) = run_once(engines[reference_engine].1.as_ref(), set, threads, true)?;
    let mut fractions = Vec::with_capacity(engines.len());
    for (e, tracer) in engines {
        let (_, answers) = run_once(tracer.as_ref(), set, threads, true)?;
        let (mut agree, mut exact) = (0, 0);
        for (t, (ours, theirs)) in answers.iter().zip(&reference).enumerate() {
            for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
                exact += a.agrees(b, 1e-4) as usize;
                if a.agrees_up_to_ties(b, 1e-4, scene) {
                    agree += 1;
                } else if let Some(out) = dump.as_mut() {
                    let ray = &set.tiles[t][k];
                    let _ = writeln!(
                        out,
                        "{} {} ray {:?} {:?} t_min {} t_max {}: {a:?} vs reference {b:?}",
                        e.name(set.kind),
                        set.kind.name(),
                        ray.origin.to_array(),
                        ray.dir.to_array(),
                        ray.t_min,
                        ray.t_max
                    );
                }
            }
        }
        fractions.push((agree as f64 / rays as f64, exact as f64 / rays as f64));
    }
    Ok(fractions)
}
