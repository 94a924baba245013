//! Instancing ([`rt::compile::instance`]): a scene compiled with its `model` meshes instanced
//! gives the hits and the image of the same scene flattened, bit for bit, with every engine and
//! packing, in both intersection modes; and the instance culling (the object-space tree with
//! padded boxes) never loses a hit that brute force over the placed triangles finds, on rays made
//! to graze, to pass through vertices and edges, at huge and tiny scales.

mod common;

use common::*;
use glam::Vec3;
use rt::compile::{CompileOptions, CompiledScene, Instancing, Intersection, Settings};
use rt::render::{RenderOptions, render};
use rt::trace::stream::{Engine, Packing, Packings};
use rt::trace::{Hit, Ray, scalar};
use std::path::{Path, PathBuf};

fn options(instancing: Instancing, intersection: Intersection) -> CompileOptions {
    CompileOptions {
        instancing,
        settings: Settings { intersection, ..Settings::default() },
        ..CompileOptions::default()
    }
}

/// What a hit means independently of primitive numbering: `t`, `u`, `v` to the bit, the
/// triangle's vertices, its material and source line.
type Meaning = Option<(u32, u32, u32, [[u32; 3]; 3], u32, u32)>;

fn meaning(scene: &CompiledScene, hit: &Hit) -> Meaning {
    hit.is_hit().then(|| {
        let p = hit.prim as usize;
        let v = if p < scene.triangle_count() {
            scene.triangle_vertices(p).map(|v| v.to_array().map(f32::to_bits))
        } else {
            [[0; 3]; 3]
        };
        (hit.t.to_bits(), hit.u.to_bits(), hit.v.to_bits(), v, scene.material_of(p), scene.line_of(p))
    })
}

/// The test scenes: chess (small) and the synthetic scene at three scales and offsets.
fn scenes(dir: &TempDir) -> Vec<(String, PathBuf, Option<String>)> {
    let (chess, chess_path) = small_chess(96);
    vec![
        ("chess".into(), chess_path, Some(chess)),
        ("synthetic".into(), instanced_scene(dir, "a.test", 1.0, [0.0; 3], 48), None),
        ("tiny".into(), instanced_scene(dir, "b.test", 1e-4, [3e-3, -1e-3, 0.0], 32), None),
        ("huge, far".into(), instanced_scene(dir, "c.test", 3e3, [1e6, 2e5, -4e5], 32), None),
    ]
}

fn compile_scene(path: &Path, text: &Option<String>, options: &CompileOptions) -> CompiledScene {
    match text {
        Some(text) => compile_text_at(text, path, options),
        None => compile_file(path, options),
    }
}

fn rgb8(scene: &CompiledScene, engine: Engine, packing: Packing) -> Vec<u8> {
    let packings = Packings { primary: packing, shadow: packing, reflection: packing };
    let options = RenderOptions { threads: 2, engine, packings, ..RenderOptions::default() };
    let rendered = render(scene, &options, None, None).expect("not cancelled");
    assert_all_finite(&rendered.pixels, "instancing");
    rt::image_io::to_rgb8(&rendered.pixels)
}

#[test]
fn images_are_byte_identical_instanced_and_flattened() {
    let dir = TempDir::new("inst-images");
    for (name, path, text) in scenes(&dir) {
        for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
            let flat = compile_scene(&path, &text, &options(Instancing::Off, mode));
            assert!(flat.instances.is_empty());
            let expect = rgb8(&flat, Engine::Packet, Packing::Group);
            assert_eq!(
                expect,
                rgb8(&flat, Engine::Scalar, Packing::Group),
                "{name} {mode:?}: flattened scalar"
            );
            for instancing in [Instancing::Auto, Instancing::On] {
                let inst = compile_scene(&path, &text, &options(instancing, mode));
                assert!(!inst.instances.is_empty(), "{name}: {instancing:?} instances something");
                assert_eq!(inst.triangle_count(), flat.triangle_count());
                for (engine, packing) in [
                    (Engine::Scalar, Packing::Group),
                    (Engine::Packet, Packing::Group),
                    (Engine::Packet, Packing::Sorted),
                    (Engine::Packet, Packing::Plain),
                    (Engine::Packet, Packing::Unpacked),
                ] {
                    let got = rgb8(&inst, engine, packing);
                    let off = got.iter().zip(&expect).filter(|(a, b)| a != b).count();
                    assert_eq!(off, 0, "{name} {mode:?} {instancing:?} {engine:?} {packing:?}: bytes differ");
                }
            }
        }
    }
}

#[test]
fn the_tie_rule_makes_the_image_independent_of_the_tree() {
    // Coplanar faces hit at the same t (chess's board and piece bases, the synthetic scene's two
    // overlapping quads) resolve by the primitives, not by their numbering: every preset gives
    // the same bytes.
    let dir = TempDir::new("inst-ties");
    for (name, path, text) in scenes(&dir).into_iter().take(2) {
        let mut images = Vec::new();
        for bvh_quality in
            [rt::compile::BvhQuality::Fastest, rt::compile::BvhQuality::Medium, rt::compile::BvhQuality::Slow]
        {
            let scene =
                compile_scene(&path, &text, &CompileOptions { bvh_quality, ..CompileOptions::default() });
            images.push(rgb8(&scene, Engine::Packet, Packing::Group));
        }
        assert!(images.windows(2).all(|w| w[0] == w[1]), "{name}: the image depends on the preset");
    }
}

/// Rays made to stress the culling of instances: through the placed vertices and edge midpoints
/// of instanced triangles, from random points; along the plane of a triangle (grazing); and the
/// random rays of the other tests.
fn adversarial_rays(scene: &CompiledScene, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = Pcg::new(seed);
    let mut rays = random_rays(scene, n, seed);
    let range = scene.instances.range.clone();
    let root = &scene.nodes[0];
    let (lo, hi) = (Vec3::from(root.min), Vec3::from(root.max));
    let extent = (hi - lo).max_element();
    for i in 0..n {
        let prim = range.start as usize + rng.next_u32() as usize % range.len();
        let [a, b, c] = scene.triangle_vertices(prim);
        let target = match i % 4 {
            0 => a,
            1 => (a + b) * 0.5,
            2 => b + (c - b) * rng.f32(),
            _ => (a + b + c) / 3.0,
        };
        let origin = if i % 3 == 0 {
            // In the triangle's plane, outside it: a grazing ray.
            target + ((a - c) * (1.0 + rng.f32()) + (b - c) * rng.f32()) * 3.0
        } else {
            target + rng.direction() * extent * rng.range(0.01, 1.0)
        };
        let dir = target - origin;
        if dir != Vec3::ZERO {
            rays.push(Ray { origin, dir, t_min: 0.0, t_max: f32::INFINITY });
            // Ending exactly at the target, and starting just before it.
            rays.push(Ray { origin, dir, t_min: 0.0, t_max: 1.0 });
            rays.push(Ray { origin, dir, t_min: 0.999, t_max: f32::INFINITY });
        }
    }
    rays
}

#[test]
fn instanced_hits_equal_brute_force_and_the_flattened_scene() {
    let dir = TempDir::new("inst-brute");
    for (name, path, text) in scenes(&dir) {
        for mode in [Intersection::Watertight, Intersection::MollerTrumbore] {
            let flat = compile_scene(&path, &text, &options(Instancing::Off, mode));
            let inst = compile_scene(&path, &text, &options(Instancing::On, mode));
            let n = if inst.triangle_count() > 10_000 { 400 } else { 3000 };
            let rays = adversarial_rays(&inst, n, 23);
            let mut hits = 0;
            for (i, ray) in rays.iter().enumerate() {
                // Möller–Trumbore too: its candidates beside a sliver (the bumpy mesh's poles),
                // which trees used to cull or keep by the tightness of their boxes, count only
                // where the ray enters the triangle's box by their `t`, in every tree and in
                // brute force alike.
                let got = scalar::intersect(&inst, ray);
                assert_eq!(got, scalar::intersect_brute(&inst, ray), "{name} {mode:?}: ray {i} {ray:?}");
                let flat_brute = scalar::intersect_brute(&flat, ray);
                assert_eq!(
                    meaning(&inst, &got),
                    meaning(&flat, &flat_brute),
                    "{name} {mode:?}: ray {i} {ray:?}"
                );
                assert_eq!(
                    scalar::intersect(&flat, ray),
                    flat_brute,
                    "{name} {mode:?}: flattened ray {i} {ray:?}"
                );
                let blocked = scalar::occluded(&inst, ray);
                assert_eq!(blocked, scalar::occluded_brute(&inst, ray), "{name} {mode:?}: occluded {i}");
                assert_eq!(blocked, scalar::occluded_brute(&flat, ray), "{name} {mode:?}: occluded {i}");
                assert_eq!(blocked, scalar::occluded(&flat, ray), "{name} {mode:?}: flattened occluded {i}");
                hits += got.is_hit() as usize;
            }
            assert!(hits > rays.len() / 4, "{name}: only {hits} of {} rays hit", rays.len());
        }
    }
}

#[test]
fn instancing_shares_meshes_and_keeps_the_accessors() {
    let (text, path) = small_chess(64);
    let flat = compile_text_at(&text, &path, &CompileOptions::default());
    let auto = compile_text_at(&text, &path, &options(Instancing::Auto, Intersection::Watertight));
    let on = compile_text_at(&text, &path, &options(Instancing::On, Intersection::Watertight));
    // Chess: 34 model lines over 8 mesh files; Auto instances the 6 meshes placed twice or more
    // (32 pieces), not the board and the sky.
    assert_eq!((on.instances.list.len(), on.instances.meshes.len()), (34, 8));
    assert_eq!((auto.instances.list.len(), auto.instances.meshes.len()), (32, 6));
    assert!(on.triangles.is_empty() || on.triangles.len() == 2, "only the floor's tri lines stay flat");
    for scene in [&auto, &on] {
        assert_eq!(scene.triangle_count(), flat.triangle_count());
        assert!(scene.trace_bytes() < flat.trace_bytes(), "instancing stores less");
        assert_eq!(scene.features, flat.features);
        scene.validate().expect("a valid two-level tree");
    }
}

/// `--object-culling` on an instanced scene: a ray that misses an instance's bounding sphere
/// hits none of its placed triangles (brute force over them), on the adversarial rays at every
/// scale, and the engines that use the cull (single rays of the 4-wide tree, packets) still give
/// the scalar oracle's hits and images.
#[test]
fn instance_spheres_cull_only_rays_that_miss_every_placed_triangle() {
    use rt::trace::triangle::{self, Tri};
    let dir = TempDir::new("inst-spheres");
    for (name, path, text) in scenes(&dir) {
        let mode = Intersection::Watertight;
        let plain = compile_scene(&path, &text, &options(Instancing::On, mode));
        let culled = compile_scene(
            &path,
            &text,
            &CompileOptions { object_culling: true, ..options(Instancing::On, mode) },
        );
        assert!(culled.instances.culling && !plain.instances.culling);
        let rays = adversarial_rays(&culled, 400, 29);
        let (mut missed, mut tested) = (0usize, 0usize);
        for (i, ray) in rays.iter().enumerate() {
            let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
            for inst in &culled.instances.list {
                tested += 1;
                if !inst.sphere_missed(o, d, ray.t_min, ray.t_max) {
                    continue;
                }
                missed += 1;
                let count = culled.instances.meshes[inst.mesh as usize].triangles.len() as u32;
                for prim in inst.first..inst.first + count {
                    let [v0, v1, v2] = culled.triangle_vertices(prim as usize).map(|v| v.to_array());
                    let tri = Tri { mode: culled.triangles.mode, v0, v1, v2 };
                    assert!(
                        triangle::intersect1(&tri, o, d, ray.t_min, ray.t_max).is_none(),
                        "{name}: ray {i} {ray:?} misses the sphere of the instance at {} but hits {prim}",
                        inst.first
                    );
                }
            }
            let oracle = scalar::intersect(&culled, ray);
            assert_eq!(rt::trace::wide::intersect1(&culled, ray), oracle, "{name}: ray {i}");
            assert_eq!(
                rt::trace::wide::occluded1(&culled, ray),
                scalar::occluded(&culled, ray),
                "{name}: ray {i}"
            );
        }
        // The test culls: a good share of (ray, instance) pairs miss the sphere.
        assert!(missed * 10 > tested, "{name}: only {missed} of {tested} tests culled");
        assert_eq!(
            rgb8(&culled, Engine::Packet, Packing::Group),
            rgb8(&plain, Engine::Packet, Packing::Group),
            "{name}: the image with instance culling"
        );
    }
}

#[test]
fn instance_culling_keeps_what_the_flattened_scene_takes_under_moller_trumbore() {
    // Found by fuzzing: scenes/dice.test with a corner of the die moved to z = 2³¹ and a pip of
    // radius 2³², so that the camera sits inside a sphere 4·10⁹ across and rays come back to the
    // sky and ground meshes from that far. There the box tests (and Möller–Trumbore's test of a
    // triangle's box) keep rays that miss a box by up to 2⁻¹⁵ of the distance, tens of thousands
    // of units, and the instances' bounding spheres culled what the flattened tree kept.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/dice.test");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replacen("vertex -1 -1 -1\n", "vertex -1 -1 2147483648\n", 1)
        .replacen("sphere -1 -.5 +.5 0.15\n", "sphere -1 -.5 +.5 4294967296\n", 1)
        .replacen("size 640 480\n", "size 12 9\n", 1)
        .replacen("maxdepth 8\n", "maxdepth 4\n", 1)
        .replacen("areasamples 32\n", "areasamples 4\n", 1);
    let flat = compile_text_at(&text, &path, &options(Instancing::Off, Intersection::MollerTrumbore));
    let culled = compile_text_at(
        &text,
        &path,
        &CompileOptions { object_culling: true, ..options(Instancing::On, Intersection::MollerTrumbore) },
    );
    assert!(
        !culled.instances.list.is_empty() && culled.instances.culling,
        "the sky and the ground are instances"
    );
    let expected = rgb8(&flat, Engine::Scalar, Packing::Group);
    for packing in [Packing::Group, Packing::Unpacked] {
        let got = rgb8(&culled, Engine::Packet, packing);
        let differ = got.iter().zip(&expected).filter(|(a, b)| a != b).count();
        assert_eq!(differ, 0, "{packing:?}: {differ} bytes differ from the flattened scene's");
    }
}
