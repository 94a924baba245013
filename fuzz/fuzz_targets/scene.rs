//! Any bytes as a scene file: the parser must return a scene or errors, never panic, hang or
//! allocate without bound; a scene it accepts must compile, and render a few pixels, likewise.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rt::compile::{CompileOptions, compile};
use rt::render::{Part, RenderOptions, render};
use rt::scene::{Limits, parse_str};
use rt::util::rect::PixelRect as Tile;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    // Small limits, so that an accepted scene is quick to compile and render.
    let limits = Limits {
        max_pixels: 1 << 12,
        max_depth: 8,
        max_vertices: 1 << 12,
        max_area_samples: 16,
        max_primitives: 1 << 12,
        max_memory: 256 << 20,
    };
    // `model` names resolve beside this (non-existent) file: they fail to load, as they should.
    let Ok(desc) = parse_str(&text, Path::new("fuzz/scene.test"), &limits) else { return };
    let scene = compile(&desc, &CompileOptions::default());
    // A corner of the image, so the render stays bounded.
    let part = Part::Rect(Tile { x0: 0, y0: 0, x1: scene.width.min(8), y1: scene.height.min(8) });
    let options = RenderOptions { threads: 1, part: Some(part), ..RenderOptions::default() };
    let _ = render(&scene, &options, None, None);
});
