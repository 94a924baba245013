//! `--spp N`: stratified samples per pixel. The image converges to the exact pixel coverage of a
//! triangle, and is the same bit for bit for every thread count, engine and tile size.

mod common;

use common::*;
use rt::render::{RenderOptions, render};
use rt::trace::stream::Engine;

/// The triangle of [`EDGES`] in image coordinates (pixels from the top left corner).
const TRIANGLE: [(f64, f64); 3] = [(2.3, 27.9), (17.6, 3.1), (30.2, 24.7)];

/// A white, unlit (ambient 1) triangle on black, seen by a 90° camera on the plane z = -1, so that
/// image point (x, y) of the 32×32 image is world point ((x - 16)/16, (16 - y)/16, -1).
fn edges_scene() -> String {
    let world = |(x, y): (f64, f64)| format!("{} {} -1", (x - 16.0) / 16.0, (16.0 - y) / 16.0);
    format!(
        "size 32 32\ncamera 0 0 0 0 0 -1 0 1 0 90\nambient 1 1 1\nvertex {}\nvertex {}\nvertex {}\ntri 0 1 2\n",
        world(TRIANGLE[0]),
        world(TRIANGLE[1]),
        world(TRIANGLE[2])
    )
}

/// The area of pixel (x, y) inside [`TRIANGLE`]: the pixel square clipped by each edge's half-plane
/// (Sutherland–Hodgman), then the shoelace formula.
fn coverage(x: u32, y: u32) -> f64 {
    let (x, y) = (f64::from(x), f64::from(y));
    let mut poly = vec![(x, y), (x + 1.0, y), (x + 1.0, y + 1.0), (x, y + 1.0)];
    let t = TRIANGLE;
    let orientation =
        ((t[1].0 - t[0].0) * (t[2].1 - t[0].1) - (t[1].1 - t[0].1) * (t[2].0 - t[0].0)).signum();
    for i in 0..3 {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        let side = |p: (f64, f64)| orientation * ((b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0));
        let mut out = Vec::new();
        for j in 0..poly.len() {
            let (p, q) = (poly[j], poly[(j + 1) % poly.len()]);
            let (sp, sq) = (side(p), side(q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let s = sp / (sp - sq);
                out.push((p.0 + s * (q.0 - p.0), p.1 + s * (q.1 - p.1)));
            }
        }
        poly = out;
        if poly.is_empty() {
            return 0.0;
        }
    }
    let twice: f64 = (0..poly.len())
        .map(|j| {
            let (p, q) = (poly[j], poly[(j + 1) % poly.len()]);
            p.0 * q.1 - q.0 * p.1
        })
        .sum();
    twice.abs() / 2.0
}

fn render_with(text: &str, spp: u32, threads: usize, engine: Engine, tile_size: u32) -> Vec<glam::Vec3> {
    let scene = compile_with(text, rt::compile::Settings { spp, ..Default::default() });
    let options = RenderOptions { threads, engine, tile_size: Some(tile_size), ..RenderOptions::default() };
    let rendered = render(&scene, &options, None, None).expect("not cancelled");
    assert_all_finite(&rendered.pixels, "antialiasing");
    rendered.pixels
}

#[test]
fn more_samples_converge_to_the_exact_coverage() {
    let text = edges_scene();
    let exact: Vec<f64> = (0..32).flat_map(|y| (0..32).map(move |x| coverage(x, y))).collect();
    let area: f64 = exact.iter().sum();
    let mut errors = Vec::new();
    for spp in [1, 4, 16, 64, 256] {
        let pixels = render_with(&text, spp, 2, Engine::Packet, 16);
        let sq: f64 = pixels.iter().zip(&exact).map(|(p, e)| (f64::from(p.x) - e).powi(2)).sum();
        let rmse = (sq / exact.len() as f64).sqrt();
        let total: f64 = pixels.iter().map(|p| f64::from(p.x)).sum();
        println!("spp {spp:>3}: rmse {rmse:.5}, covered {total:.3} of {area:.3} pixels");
        errors.push((spp, rmse, total));
    }
    for w in errors.windows(2) {
        assert!(
            w[1].1 < 0.7 * w[0].1,
            "spp {} rmse {} is not well below spp {} rmse {}",
            w[1].0,
            w[1].1,
            w[0].0,
            w[0].1
        );
    }
    let (_, rmse_256, total_256) = errors[4];
    assert!(rmse_256 < 0.004, "spp 256: rmse {rmse_256}");
    assert!((total_256 - area).abs() < 0.05, "spp 256 covers {total_256} pixels, the triangle {area}");
}

/// A scene with every kind of ray: an area light (its samples per pixel sample), a mirror, a sphere.
const EVERYTHING: &str = "size 40 30\ncamera 0 -3 3 0 0 0 0 1 1 45\nareasamples 4\narea 1 -1 3 0.5\n\
                          point -2 2 2 0.4 0.4 0.4\ndiffuse 0.6 0.5 0.4\nspecular 0.3 0.3 0.3\nshininess 20\n\
                          sphere 0.3 0.2 0.5 0.5\nvertex -2 -2 0\nvertex 2 -2 0\nvertex 2 2 0\nvertex -2 2 0\n\
                          tri 0 1 2\ntri 0 2 3\n";

#[test]
fn samples_are_the_same_for_every_thread_count_engine_and_tile_size() {
    let reference = render_with(EVERYTHING, 4, 1, Engine::Packet, 16);
    assert_eq!(reference, render_with(EVERYTHING, 4, 2, Engine::Packet, 16), "threads");
    assert_eq!(reference, render_with(EVERYTHING, 4, 2, Engine::Scalar, 16), "engine");
    assert_eq!(reference, render_with(EVERYTHING, 4, 2, Engine::Packet, 5), "tile size");
    assert_ne!(reference, render_with(EVERYTHING, 1, 2, Engine::Packet, 16), "spp 4 against 1");
}

/// One sample per pixel is the course's image: pixel centres, the area-light patterns of before.
#[test]
fn one_sample_is_the_default_image() {
    let scene = compile_text(EVERYTHING);
    let default =
        render(&scene, &RenderOptions { threads: 2, ..RenderOptions::default() }, None, None).unwrap();
    assert_eq!(rt::compile::Settings::default().spp, 1);
    let centre = render_with(EVERYTHING, 1, 2, Engine::Packet, 16);
    assert_eq!(default.pixels, centre);
    let scene4 = compile_with(EVERYTHING, rt::compile::Settings { spp: 4, ..Default::default() });
    let four =
        render(&scene4, &RenderOptions { threads: 2, ..RenderOptions::default() }, None, None).unwrap();
    assert_eq!(four.counts.primary, 4 * default.counts.primary);
}
