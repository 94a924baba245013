//! `--area-sampling adaptive`: a pilot of about √N of an area light's N samples, the rest traced
//! only where the pilot's shadow rays disagree. The image is the same for every thread count,
//! engine and packing, equals the fixed-count image where the pilot sees the light's visibility
//! right, and nowhere changes a scene without area lights.

mod common;

use common::*;
use rt::compile::{AreaSampling, Settings};
use rt::render::{RenderOptions, render};
use rt::trace::stream::{Engine, Packing, Packings};

/// A floor lit by two area lights through a sphere, a thin bar and a translucent sphere: umbrae,
/// penumbrae, a shadow too thin for some pilots, translucent shadows and a mirror.
const PENUMBRAE: &str = "size 96 64\ncamera 0 -5 3 0 0 0.5 0 0 1 45\nareasamples 64\narea 2 -2 5 0.8\n\
    area -3 1 4 0.5 .3 .2 .1\npoint 0 -3 3 .2 .2 .2\ndiffuse .7 .7 .7\nspecular .2 .2 .2\n\
    shininess 30\nvertex -4 -4 0\nvertex 4 -4 0\nvertex 4 4 0\nvertex -4 4 0\n\
    tri 0 1 2\ntri 0 2 3\nsphere 0 0 0.8 0.8\nsphere -1.2 -0.8 1.2 0.04\ntranslucency .6\n\
    sphere 1.5 0 0.5 0.5\n";

fn pixels(
    text: &str,
    sampling: AreaSampling,
    samples: Option<u32>,
    engine: Engine,
    threads: usize,
) -> Vec<glam::Vec3> {
    let scene = compile_with(
        text,
        Settings { area_sampling: sampling, area_samples: samples, ..Settings::default() },
    );
    let r =
        render(&scene, &RenderOptions { threads, engine, ..RenderOptions::default() }, None, None).unwrap();
    assert_all_finite(&r.pixels, "area sampling");
    r.pixels
}

/// Mean absolute difference per channel, and the share of pixels differing by more than `tol`.
fn difference(a: &[glam::Vec3], b: &[glam::Vec3], tol: f32) -> (f32, f64) {
    let mean =
        a.iter().zip(b).map(|(p, q)| (*p - *q).abs().element_sum()).sum::<f32>() / (3 * a.len()) as f32;
    let over = a.iter().zip(b).filter(|(p, q)| (**p - **q).abs().max_element() > tol).count();
    (mean, over as f64 / a.len() as f64)
}

#[test]
fn adaptive_images_do_not_depend_on_threads_engine_or_packing() {
    let one = pixels(PENUMBRAE, AreaSampling::Adaptive, None, Engine::Packet, 1);
    for threads in [2, 3] {
        assert!(
            one == pixels(PENUMBRAE, AreaSampling::Adaptive, None, Engine::Packet, threads),
            "{threads} threads"
        );
    }
    assert!(one == pixels(PENUMBRAE, AreaSampling::Adaptive, None, Engine::Scalar, 2), "scalar differs");
    let scene =
        compile_with(PENUMBRAE, Settings { area_sampling: AreaSampling::Adaptive, ..Settings::default() });
    for p in [Packing::Sorted, Packing::Plain, Packing::Unpacked] {
        let options = RenderOptions {
            threads: 2,
            packings: Packings { primary: p, shadow: p, reflection: p },
            ..Default::default()
        };
        assert!(one == render(&scene, &options, None, None).unwrap().pixels, "{p:?} differs");
    }
}

#[test]
fn adaptive_traces_fewer_rays_and_stays_close_to_the_fixed_image() {
    let fixed = pixels(PENUMBRAE, AreaSampling::Fixed, None, Engine::Packet, 2);
    let adaptive = pixels(PENUMBRAE, AreaSampling::Adaptive, None, Engine::Packet, 2);
    let (mean, over) = difference(&adaptive, &fixed, 4.0 / 255.0);
    // Where they differ, the 8 pilots of 64 missed part of a shadow edge or the thin sphere.
    eprintln!("adaptive against fixed, 64 samples: mean {mean:.2e}, {:.2}% over 4/255", 100.0 * over);
    assert!(mean < 1e-3 && over < 0.02, "adaptive is off the fixed image: mean {mean}, {over} over 4/255");
    let counts = |sampling| {
        let scene = compile_with(PENUMBRAE, Settings { area_sampling: sampling, ..Settings::default() });
        render(&scene, &RenderOptions { threads: 2, ..Default::default() }, None, None).unwrap().counts.shadow
    };
    let (f, a) = (counts(AreaSampling::Fixed), counts(AreaSampling::Adaptive));
    assert!(a * 2 < f, "adaptive traced {a} shadow rays, fixed {f}");
}

#[test]
fn adaptive_equals_fixed_where_the_light_is_seen_whole_or_not_at_all() {
    // No occluder between the floor and the light: every pilot agrees, and the untraced samples
    // add their unshadowed terms, so the image is the fixed one up to the order of the sums.
    let open = "size 48 32\ncamera 0 -5 3 0 0 0.5 0 0 1 45\nareasamples 64\narea 2 -2 5 0.8\n\
                diffuse .7 .7 .7\nspecular .2 .2 .2\nshininess 30\nvertex -4 -4 0\nvertex 4 -4 0\n\
                vertex 4 4 0\nvertex -4 4 0\ntri 0 1 2\ntri 0 2 3\n";
    let fixed = pixels(open, AreaSampling::Fixed, None, Engine::Packet, 2);
    let adaptive = pixels(open, AreaSampling::Adaptive, None, Engine::Packet, 2);
    for (a, f) in adaptive.iter().zip(&fixed) {
        assert!((*a - *f).abs().max_element() <= 1e-5 * f.max_element().max(1.0), "{a} vs {f}");
    }
    // Three samples or fewer are all pilot: the same samples traced, only summed in another order.
    for n in [1, 2, 3] {
        let fixed = pixels(PENUMBRAE, AreaSampling::Fixed, Some(n), Engine::Packet, 2);
        let adaptive = pixels(PENUMBRAE, AreaSampling::Adaptive, Some(n), Engine::Packet, 2);
        let (mean, _) = difference(&adaptive, &fixed, 0.0);
        assert!(mean < 1e-6, "{n} samples: mean difference {mean}");
    }
}

#[test]
fn adaptive_converges_with_the_sample_count() {
    // Against a 1024-sample fixed reference, the adaptive error falls as N grows.
    let reference = pixels(PENUMBRAE, AreaSampling::Fixed, Some(1024), Engine::Packet, 2);
    let errors: Vec<f32> = [4, 16, 64, 256]
        .iter()
        .map(|&n| {
            difference(
                &pixels(PENUMBRAE, AreaSampling::Adaptive, Some(n), Engine::Packet, 2),
                &reference,
                1.0,
            )
            .0
        })
        .collect();
    eprintln!("adaptive mean error against 1024 fixed samples, N = 4, 16, 64, 256: {errors:?}");
    assert!(errors.windows(2).all(|w| w[1] < w[0]), "adaptive error does not fall with N: {errors:?}");
    assert!(errors[3] < errors[0] / 4.0, "{errors:?}");
}

#[test]
fn scenes_without_area_lights_are_unchanged() {
    for name in ["scene4-specular", "scene6"] {
        let text = scene_text(name);
        let fixed = pixels(&text, AreaSampling::Fixed, None, Engine::Packet, 2);
        assert!(fixed == pixels(&text, AreaSampling::Adaptive, None, Engine::Packet, 2), "{name} changed");
    }
}
