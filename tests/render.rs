//! Whole renders: deterministic across thread counts and engines, and doing only what the scene
//! asks for.

mod common;

use common::*;
use rt::trace::stream::Engine;

#[test]
fn images_are_identical_for_every_thread_count_and_engine() {
    for name in ["scene4-specular", "scene5", "scene6", "scene7"] {
        let scene = compile_text(&scene_text(name));
        let one = render_rgb8(&scene, Engine::Packet, 1);
        for threads in [2, 3, 5] {
            assert!(
                one == render_rgb8(&scene, Engine::Packet, threads),
                "{name}: {threads} threads differ from 1"
            );
        }
        assert!(one == render_rgb8(&scene, Engine::Scalar, 2), "{name}: scalar and packet images differ");
    }
}

#[test]
fn every_packing_gives_the_same_image() {
    use rt::trace::stream::{Packing, Packings};
    for name in ["scene5", "scene6"] {
        let scene = compile_text(&scene_text(name));
        let reference = render_rgb8(&scene, Engine::Scalar, 1);
        for p in [Packing::Group, Packing::Sorted, Packing::Plain, Packing::Unpacked] {
            let packings = Packings { primary: p, shadow: p, reflection: p };
            let options = rt::render::RenderOptions { threads: 2, packings, ..Default::default() };
            let image = rt::render::render(&scene, &options, None, None).unwrap();
            assert!(reference == rt::image_io::to_rgb8(&image.pixels), "{name}: {p:?} differs from scalar");
        }
    }
}

#[test]
fn only_what_the_scene_requires_is_traced() {
    let options = rt::render::RenderOptions { threads: 2, ..Default::default() };
    // scene2 and scene3 have no lights: no shadow rays. scene7 has no spheres.
    for (name, spheres, shadows, reflection) in [
        ("scene2", true, false, false),
        ("scene3", true, false, false),
        ("scene4-diffuse", true, true, false),
        ("scene4-specular", true, true, true),
        ("scene7", false, true, true),
    ] {
        let scene = compile_text(&scene_text(name));
        let f = scene.features;
        assert_eq!((f.spheres, f.shadows, f.reflection), (spheres, shadows, reflection), "{name}: features");
        let r = rt::render::render(&scene, &options, None, None).unwrap();
        assert_eq!(r.counts.primary, (scene.width * scene.height) as u64);
        assert_eq!(r.counts.shadow > 0, shadows, "{name}: shadow rays {}", r.counts.shadow);
        assert_eq!(r.counts.reflection > 0, reflection, "{name}: reflection rays {}", r.counts.reflection);
    }
    // maxdepth 1: no mirror rays even with specular materials.
    let text = scene_text("scene4-specular") + "\nmaxdepth 1\n";
    let scene = compile_text(&text);
    assert!(!scene.features.reflection);
    let r = rt::render::render(&scene, &options, None, None).unwrap();
    assert_eq!(r.counts.reflection, 0);
}

/// A `trinormal` triangle whose normals point against its winding is lit from the side its
/// normals face (the geometric normal follows the interpolated one), not rendered black.
#[test]
fn vertex_normals_against_the_winding_still_shade() {
    let quad = |n: &str| {
        format!(
            "size 8 8\ncamera 0 0 3 0 0 0 0 1 0 40\npoint 0 0 3 1 1 1\nambient 0 0 0\ndiffuse 1 1 1\n\
             vertexnormal -1 -1 0 {n}\nvertexnormal 1 -1 0 {n}\nvertexnormal 1 1 0 {n}\n\
             vertexnormal -1 1 0 {n}\ntrinormal 0 1 2\ntrinormal 0 2 3\n"
        )
    };
    for n in ["0 0 1", "0 0 -1"] {
        let image = render_rgb8(&compile_text(&quad(n)), Engine::Packet, 1);
        let centre = (4 * 8 + 4) * 3;
        assert!(image[centre] > 200, "normals {n}: centre pixel {}", image[centre]);
    }
}

/// A directional light given with huge components still has a unit direction and lights the scene.
#[test]
fn huge_light_directions_are_normalised_without_overflow() {
    let scene = compile_text(
        "size 8 8\ncamera 0 0 3 0 0 0 0 1 0 40\ndirectional 0 0 1e20 1 1 1\nambient 0 0 0\n\
         diffuse 1 1 1\nsphere 0 0 0 1\n",
    );
    match scene.lights[0] {
        rt::compile::Light::Directional { direction, .. } => {
            assert!((direction - glam::Vec3::Z).length() < 1e-6, "{direction:?}")
        }
        other => panic!("{other:?}"),
    }
    let image = render_rgb8(&scene, Engine::Packet, 1);
    assert!(image[(4 * 8 + 4) * 3] > 200);
}

/// The `f64` reference engine renders what the `f32` engines do, up to the error of `f32` itself:
/// on course scenes with triangles and spheres, RMSE under 0.05 and no channel more than 8 off
/// (measured: 0.003, 0.005, 0.006 at half size).
#[test]
fn the_reference_engine_renders_what_the_f32_engines_render() {
    use rt::compile::{CompileOptions, compile};
    for name in ["scene4-diffuse", "scene5", "scene6"] {
        let mut desc = parse(&scene_text(name), "test.test");
        (desc.width, desc.height) = (desc.width / 2, desc.height / 2);
        let f32_scene = compile(&desc, &CompileOptions::default());
        let f64_scene = compile(
            &desc,
            &rt::compile::CompileOptions {
                settings: rt::compile::Settings { reference: true, ..Default::default() },
                ..Default::default()
            },
        );
        assert!(f32_scene.reference.is_none(), "{name}: f64 geometry compiled without being asked for");
        let packet = render_rgb8(&f32_scene, Engine::Packet, 2);
        let reference = render_rgb8(&f64_scene, Engine::Reference, 2);
        let c = rt::compare::compare(&packet, &reference, desc.width, desc.height, 8, false);
        eprintln!("{name}: f32 packet against f64 reference: RMSE {:.4}, max {}", c.rmse, c.max_diff);
        assert!(c.rmse < 0.05 && c.max_diff <= 8, "{name}: RMSE {} max {}", c.rmse, c.max_diff);
    }
}

#[test]
fn tiles_are_32_pixels_wide_where_pixels_queue_few_rays_and_16_where_many() {
    use rt::render::{TILE_EDGE, TILE_EDGE_HEAVY, tile_size};
    let with = |lights: &str| {
        compile_text(&format!(
            "size 8 8\ncamera 0 0 5 0 0 0 0 1 0 45\ndiffuse .5 .5 .5\nsphere 0 0 0 1\n{lights}"
        ))
    };
    let points = |n: usize| (0..n).map(|i| format!("point {i} 2 3 1 1 1\n")).collect::<String>();
    // A pixel's widest level holds its ray and each light's shadow ray: 1 + 7 rays of 64 bytes
    // over 32×32 pixels is the 512 KiB of `TILE_RAY_BYTES`; one light more is over it.
    assert_eq!(TILE_EDGE, 32);
    assert_eq!(TILE_EDGE_HEAVY, 16);
    assert_eq!(tile_size(&with(&points(1)), None), TILE_EDGE);
    assert_eq!(tile_size(&with(&points(7)), None), TILE_EDGE);
    assert_eq!(tile_size(&with(&points(8)), None), TILE_EDGE_HEAVY);
    let area = "area 0 3 0 1 1 1 1\nareasamples 32\n";
    assert_eq!(tile_size(&with(area), None), TILE_EDGE_HEAVY);
    // Asked for, the edge is kept, and 0 means 1.
    assert_eq!(tile_size(&with(&points(1)), Some(5)), 5);
    assert_eq!(tile_size(&with(&points(8)), Some(48)), 48);
    assert_eq!(tile_size(&with(&points(1)), Some(0)), 1);
}

#[test]
fn images_are_identical_for_every_tile_size() {
    for name in ["scene5", "scene7"] {
        let scene = compile_text(&scene_text(name));
        let with = |tile_size| {
            let options = rt::render::RenderOptions { threads: 2, tile_size, ..Default::default() };
            rt::image_io::to_rgb8(&rt::render::render(&scene, &options, None, None).unwrap().pixels)
        };
        let chosen = with(None);
        for edge in [1, 7, 16, 32, 48] {
            assert!(chosen == with(Some(edge)), "{name}: {edge}×{edge} tiles differ from the chosen tiles");
        }
    }
}

#[test]
fn shadow_rays_are_queued_in_runs_of_hits_only_for_point_lights_without_translucency() {
    use rt::shade::shadow_run;
    let with = |extra: &str| {
        compile_text(&format!(
            "size 8 8\ncamera 0 0 5 0 0 0 0 1 0 45\ndiffuse .5 .5 .5\nsphere 0 0 0 1\n{extra}"
        ))
    };
    // A group of 64 packets of 8 rays over the lights: 512 hits for one light, 256 for two.
    assert_eq!(shadow_run(&with("point 0 2 3 1 1 1\n")), Some(512));
    assert_eq!(shadow_run(&with("point 0 2 3 1 1 1\ndirectional 0 1 1 .5 .5 .5\n")), Some(256));
    assert_eq!(shadow_run(&with("point 0 2 3 1 1 1\narea 0 3 0 1 1 1 1\n")), None);
    assert_eq!(shadow_run(&with("point 0 2 3 1 1 1\ntranslucency .5\nsphere 0 0 -3 1\n")), None);
}
