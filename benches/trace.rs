//! Criterion benchmarks of the tracing kernels: primary, shadow and reflection rays through the
//! packet engine and the scalar path, on scene7 (the dragon, 100k triangles) and on a generated
//! mesh of about a million triangles.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rt::bench::{RaySet, ray_sets};
use rt::compile::{CompileOptions, CompiledScene, compile};
use rt::scene::{Limits, parse_file, parse_str};
use rt::trace::stream::{Engine, Packings, Tracer};
use std::path::Path;

fn bench_scene(c: &mut Criterion, label: &str, scene: &CompiledScene) {
    let sets = ray_sets(scene, rt::render::tile_size(scene, None));
    let mut group = c.benchmark_group(label);
    group.sample_size(10);
    for set in &sets {
        if set.is_empty() {
            continue;
        }
        group.throughput(Throughput::Elements(set.len() as u64));
        for engine in [Engine::Packet, Engine::Scalar] {
            let name = format!("{}/{:?}", set.kind.name(), engine).to_lowercase();
            group.bench_function(name, |b| b.iter(|| trace_set(scene, set, engine)));
        }
    }
    group.finish();
}

fn trace_set(scene: &CompiledScene, set: &RaySet, engine: Engine) -> usize {
    let mut tracer = Tracer::new(scene, engine);
    let packings = Packings::default();
    let mut hits = Vec::new();
    let mut blocked = Vec::new();
    let mut n = 0;
    for rays in &set.tiles {
        if set.kind == rt::bench::Kind::Shadow {
            tracer.occluded(rays, packings.shadow, &mut blocked);
            n += blocked.iter().filter(|b| **b).count();
        } else {
            let packing =
                if set.kind == rt::bench::Kind::Primary { packings.primary } else { packings.reflection };
            tracer.intersect(rays, packing, &mut hits);
            n += hits.iter().filter(|h| h.is_hit()).count();
        }
    }
    n
}

fn benches(c: &mut Criterion) {
    let dragon = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/conformance/scenes/scene7.test");
    let desc = parse_file(&dragon, &Limits::default()).expect("scene7");
    bench_scene(c, "scene7", &compile(&desc, &CompileOptions::default()));
    let text = rt::bench::generated_mesh(1_000_000);
    let desc = parse_str(&text, Path::new("million.test"), &Limits::default()).expect("generated mesh");
    let scene = compile(&desc, &CompileOptions::default());
    bench_scene(c, &format!("mesh{}k", scene.triangle_count() / 1000), &scene);
}

criterion_group!(trace, benches);
criterion_main!(trace);
