//! rt as a library: parse a scene, compile it, render it with 4 samples per pixel and write the
//! linear floats as OpenEXR and the 8-bit image as PNG.
//!
//! `cargo run --release --example render_scene [OUT_DIR]` (default: the system temp folder).

use rt::compile::{CompileOptions, compile};
use rt::render::{RenderOptions, render};
use rt::scene::{Limits, parse_str};
use std::path::{Path, PathBuf};

/// A scene in the course format: two spheres on a mirror floor under a point light.
const SCENE: &str = "\
size 320 240
camera 0 -4 2 0 0 0.5 0 0 1 45
point 2 -2 5 0.9 0.9 0.9
ambient 0.1 0.1 0.1
diffuse 0.8 0.2 0.1
specular 0.3 0.3 0.3
shininess 40
sphere -0.7 0 0.6 0.6
diffuse 0.1 0.3 0.8
sphere 0.8 0.4 0.5 0.5
diffuse 0.3 0.3 0.3
specular 0.5 0.5 0.5
vertex -3 -3 0
vertex 3 -3 0
vertex 3 3 0
vertex -3 3 0
tri 0 1 2
tri 0 2 3
";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = std::env::args().nth(1).map_or_else(std::env::temp_dir, PathBuf::from);

    // Text → scene description (errors name file:line) → compiled scene (flat arrays + BVH).
    let desc = parse_str(SCENE, Path::new("example.test"), &Limits::default())?;
    let mut compile_options = CompileOptions::default();
    compile_options.settings.spp = 4;
    let scene = compile(&desc, &compile_options);

    // Render on every core; the pixels are linear RGB, row-major from the top left.
    let options = RenderOptions { compile: compile_options, ..RenderOptions::default() };
    let rendered = render(&scene, &options, None, None)?;
    println!(
        "{}x{} pixels, {} rays in {:.3} s",
        rendered.width,
        rendered.height,
        rendered.counts.total(),
        rendered.time.as_secs_f64()
    );

    // The extension picks the format: 8 bits with the course's truncation, or the floats.
    for name in ["example.png", "example.exr"] {
        let path = out_dir.join(name);
        rt::image_io::write_image(&path, rendered.width, rendered.height, &rendered.pixels)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
