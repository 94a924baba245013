//! One rule for every image rt writes (render, merge, heatmap): the extension picks the format,
//! an unknown one is refused before any work. `.exr` and `.pfm` hold the render's linear floats
//! exactly; `.png` and `.ppm` its 8-bit truncation.

mod common;

use common::*;
use rt::render::{RenderOptions, render};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("rt-formats-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Scratch(dir)
    }

    fn path(&self, name: &str) -> String {
        self.0.join(name).display().to_string()
    }

    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn rt(args: &[&str]) -> Output {
    Command::new(RT).args(args).stdin(Stdio::null()).output().expect("run rt")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A bright point light: many pixels above 1, which 8 bits clamp and floats keep.
const BRIGHT: &str = "size 24 16\ncamera 0 0 4 0 0 0 0 1 0 45\npoint 1 1 3 3 2.5 2\n\
                      diffuse 0.9 0.6 0.3\nspecular 0.5 0.5 0.5\nshininess 30\nsphere 0 0 0 1\n";

fn reference_pixels() -> Vec<glam::Vec3> {
    let scene = compile_text(BRIGHT);
    render(&scene, &RenderOptions { threads: 2, ..RenderOptions::default() }, None, None).unwrap().pixels
}

fn render_to(dir: &Scratch, name: &str) -> String {
    let scene = dir.path("bright.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let out = dir.path(name);
    let o = rt(&["-q", "--threads", "2", "-o", &out, &scene]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    out
}

#[test]
fn exr_holds_the_render_exactly() {
    let dir = Scratch::new("exr");
    let out = render_to(&dir, "b.EXR");
    let img = image::open(&out).expect("an OpenEXR file the image crate reads").into_rgb32f();
    assert_eq!(img.dimensions(), (24, 16));
    let expected = reference_pixels();
    let floats: Vec<f32> = expected.iter().flat_map(|p| p.to_array()).collect();
    assert_eq!(img.as_raw(), &floats, "EXR round trip");
    assert!(floats.iter().any(|&v| v > 1.0), "the scene has values above 1");
}

#[test]
fn pfm_holds_the_render_exactly_bottom_row_first() {
    let dir = Scratch::new("pfm");
    let out = render_to(&dir, "b.pfm");
    let bytes = std::fs::read(&out).unwrap();
    let header = b"PF\n24 16\n-1.0\n";
    assert_eq!(&bytes[..header.len()], header);
    let data = &bytes[header.len()..];
    assert_eq!(data.len(), 24 * 16 * 3 * 4);
    let expected = reference_pixels();
    for (row, chunk) in data.chunks_exact(24 * 12).enumerate() {
        let y = 15 - row;
        for (x, px) in chunk.chunks_exact(12).enumerate() {
            let v: Vec<f32> = px.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
            assert_eq!(v, expected[y * 24 + x].to_array(), "pixel ({x}, {y})");
        }
    }
}

#[test]
fn png_and_ppm_keep_the_course_truncation() {
    let dir = Scratch::new("png");
    let expected = rt::image_io::to_rgb8(&reference_pixels());
    for name in ["b.png", "b.ppm"] {
        let out = render_to(&dir, name);
        let (w, h, rgb) = rt::image_io::read_rgb8(Path::new(&out)).unwrap();
        assert_eq!((w, h), (24, 16));
        assert_eq!(rgb, expected, "{name}");
    }
    assert!(std::fs::read(dir.path("b.ppm")).unwrap().starts_with(b"P6\n"));
}

#[test]
fn unknown_extensions_are_refused_before_any_work_everywhere() {
    let dir = Scratch::new("unknown");
    let scene = dir.path("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let png = render_to(&dir, "a.png");
    let expected = |path: &str, ext: &str| {
        format!(
            "{path}: unsupported image type `.{ext}` (expected .png or .ppm for 8 bits, .exr or .pfm for linear float)"
        )
    };
    // Render.
    let jpg = dir.path("x.jpg");
    let o = rt(&["-o", &jpg, &scene]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o), format!("rt: {}\n", expected(&jpg, "jpg")));
    // Heatmap: refused before the images are read (the second one does not exist).
    let heat = dir.path("h.jpg");
    let o = rt(&["diff", &png, &dir.path("missing.png"), "--heatmap", &heat]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o), format!("rt: heatmap: {}\n", expected(&heat, "jpg")));
    // Merge: refused before the parts are read (there are none).
    let merged = dir.path("m.tga");
    let o = rt(&["merge", "-o", &merged, &dir.path("missing.part-1-of-2.png")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains(&expected(&merged, "tga")), "{}", stderr(&o));
    assert_eq!(dir.names(), ["a.png", "bright.test", "s.test"]);
}

#[test]
fn heatmaps_follow_the_extension() {
    let dir = Scratch::new("heat");
    let a = render_to(&dir, "a.png");
    let ppm = dir.path("h.ppm");
    let exr = dir.path("h.exr");
    for heat in [&ppm, &exr] {
        let o = rt(&["diff", &a, &a, "--heatmap", heat]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    // A binary PPM (P6), not the PAM (P7) the image crate writes by default.
    assert!(std::fs::read(&ppm).unwrap().starts_with(b"P6\n24 16 255\n"));
    let img = image::open(&exr).unwrap().into_rgb32f();
    assert!(img.as_raw().iter().all(|&v| v == 0.0), "identical images: a black heatmap");
}

#[test]
fn merge_refuses_float_output() {
    let dir = Scratch::new("merge");
    let scene = dir.path("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    for k in ["1/2", "2/2"] {
        let o = rt(&["-q", "--tile", k, &scene]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let parts = [dir.path("s.part-1-of-2.png"), dir.path("s.part-2-of-2.png")];
    let exr = dir.path("m.exr");
    let o = rt(&["merge", "-o", &exr, &parts[0], &parts[1]]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!(
            "rt: {exr}: rt merge writes .png or .ppm: partial images hold 8-bit pixels (render the \
             whole image to get .exr or .pfm)\n"
        )
    );
    let o = rt(&["merge", "-o", &dir.path("m.ppm"), &parts[0], &parts[1]]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn the_output_folder_is_checked_before_the_render() {
    let dir = Scratch::new("folder");
    let scene = dir.path("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let missing = dir.path("no-such-folder/x.png");
    let o = rt(&["-o", &missing, &scene]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.starts_with(&format!("rt: {missing}: cannot write into folder {}: ", dir.path("no-such-folder"))),
        "{err}"
    );
    let o = rt(&["-o", &dir.0.display().to_string(), &scene]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!("rt: {}: is a folder; name an image file (.png, .ppm, .exr or .pfm)\n", dir.0.display())
    );
    // Neither took render time: no summary, no image.
    assert!(o.stdout.is_empty());
    assert_eq!(dir.names(), ["s.test"]);
}
