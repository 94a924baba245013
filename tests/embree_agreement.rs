//! rt against Embree 3 on every conformance scene: the same compiled triangles (spheres as Embree
//! user geometry calling rt's sphere test), the same rays, and at least 99.99% agreement on hit or
//! miss, primitive and `t` (within 1e-4 relative) for primary and shadow rays, reflection rays
//! reported too. A ray through the shared edge of two triangles may hit either: such a tie (same
//! `t`, two triangles with a common edge) counts as agreement. `RT_DUMP=1` prints every
//! disagreement.
#![cfg(feature = "embree")]

mod common;

use common::*;
use rt::bench::embree::{EmbreeInput, EmbreeTracer};
use rt::bench::{BenchEngine, Kind, RtTracer, TileTracer, ray_sets};
use rt::trace::stream::{Engine, Packings};

#[test]
fn rt_agrees_with_embree_on_every_conformance_scene() {
    let mut failures = Vec::new();
    println!("{:<16} {:<10} {:>8} {:>10} {:>10}", "scene", "kind", "rays", "embree-1", "embree-8");
    for name in SCENES {
        let scene = compile_text(&scene_text(name));
        let input = EmbreeInput::new(&scene, 1).expect("embree device");
        let (embree, _) = input.build(true).expect("embree scene");
        let e1 = EmbreeTracer { scene: &embree, engine: BenchEngine::Embree1 };
        let e8 = EmbreeTracer { scene: &embree, engine: BenchEngine::Embree8 { coherent: true } };
        let packings = Packings::default();
        for set in ray_sets(&scene, 16) {
            if set.is_empty() {
                continue;
            }
            let packing = match set.kind {
                Kind::Primary => packings.primary,
                Kind::Shadow => packings.shadow,
                Kind::Reflection => packings.reflection,
            };
            let ours = RtTracer { scene: &scene, engine: Engine::Packet, packing, isa: None };
            let (mut total, mut agree1, mut agree8) = (0usize, 0usize, 0usize);
            let mut out = Vec::new();
            for rays in &set.tiles {
                ours.trace(set.kind, rays, &mut out);
                let a1 = e1.answers(set.kind, rays);
                let a8 = e8.answers(set.kind, rays);
                for (((o, x1), x8), ray) in out.iter().zip(&a1).zip(&a8).zip(rays) {
                    total += 1;
                    let (ok1, ok8) =
                        (o.agrees_up_to_ties(x1, 1e-4, &scene), o.agrees_up_to_ties(x8, 1e-4, &scene));
                    if !ok1 && std::env::var_os("RT_DUMP").is_some() {
                        println!("  {name} {}: rt {o:?} embree {x1:?} ray {ray:?}", set.kind.name());
                    }
                    agree1 += ok1 as usize;
                    agree8 += ok8 as usize;
                }
            }
            let (f1, f8) = (agree1 as f64 / total as f64, agree8 as f64 / total as f64);
            println!(
                "{name:<16} {:<10} {total:>8} {:>9.4}% {:>9.4}%",
                set.kind.name(),
                100.0 * f1,
                100.0 * f8
            );
            if set.kind != Kind::Reflection && (f1 < 0.9999 || f8 < 0.9999) {
                failures.push(format!("{name} {}: {:.4}% / {:.4}%", set.kind.name(), 100.0 * f1, 100.0 * f8));
            }
        }
    }
    assert!(failures.is_empty(), "below 99.99% agreement:\n{}", failures.join("\n"));
}
