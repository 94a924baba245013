//! Criterion benchmarks of the tracing kernels: primary, shadow and reflection rays through the
//! packet engine and the scalar path, on scene7 (the dragon, 100k triangles) and on a generated
//! mesh of about a million triangles.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rt::bench::{RaySet, ray_sets};
use rt::compile::{CompileOptions, CompiledScene, compile};
use rt::scene::{Limits, parse_file, parse_str};
use rt::trace::stream::{Engine, Packings, Tracer};
use std::path::Path;

/// A sphere of `2·n²` triangles (a latitude–longitude grid, n ≈ 708 gives a million), lit by one
/// point light, seen by a camera that fills the frame, with a mirror material.
pub fn million_triangle_scene(n: usize) -> String {
    use std::fmt::Write;
    let mut s = String::from("size 640 480\ncamera 0 -3 1.2 0 0 0 0 0 1 45\npoint 4 -4 6 1 1 1\n");
    s += "ambient .1 .1 .1\ndiffuse .6 .5 .4\nspecular .3 .3 .3\nshininess 30\n";
    for i in 0..=n {
        let theta = std::f32::consts::PI * i as f32 / n as f32;
        for j in 0..n {
            let phi = std::f32::consts::TAU * j as f32 / n as f32;
            // A bumpy radius so the mesh is not a perfect sphere.
            let r = 1.0 + 0.05 * (7.0 * phi).sin() * (5.0 * theta).sin();
            let _ = writeln!(
                s,
                "vertex {} {} {}",
                r * theta.sin() * phi.cos(),
                r * theta.sin() * phi.sin(),
                r * theta.cos()
            );
        }
    }
    for i in 0..n {
        for j in 0..n {
            let a = i * n + j;
            let b = i * n + (j + 1) % n;
            let (c, d) = (a + n, b + n);
            let _ = writeln!(s, "tri {a} {c} {d}\ntri {a} {d} {b}");
        }
    }
    s
}

fn bench_scene(c: &mut Criterion, label: &str, scene: &CompiledScene) {
    let sets = ray_sets(scene, 16);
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
    let text = million_triangle_scene(708);
    let desc = parse_str(&text, Path::new("million.test"), &Limits::default()).expect("generated mesh");
    let scene = compile(&desc, &CompileOptions::default());
    bench_scene(c, &format!("mesh{}k", scene.triangle_count() / 1000), &scene);
}

criterion_group!(trace, benches);
criterion_main!(trace);
