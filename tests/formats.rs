//! One rule for every image rt writes (render, merge, heatmap): the extension picks the format,
//! an unknown one is refused before any work. `.exr` and `.pfm` hold the render's linear floats
//! exactly; `.png` and `.ppm` its 8-bit truncation.

mod common;

use common::*;
use rt::render::{RenderOptions, render};
use std::path::Path;
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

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

fn render_to(dir: &TempDir, name: &str) -> String {
    let scene = dir.arg("bright.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let out = dir.arg(name);
    let o = rt(&["-q", "--threads", "2", "-o", &out, &scene]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    out
}

#[test]
fn exr_holds_the_render_exactly() {
    let dir = TempDir::new("exr");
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
    let dir = TempDir::new("pfm");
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

/// `rt diff` reads every format rt writes: a float image is compared as its 8-bit image (clamped
/// and truncated, as rt writes PNG), so the four files of one render are equal to each other.
#[test]
fn diff_reads_what_rt_writes() {
    let dir = TempDir::new("diff-read");
    let names = ["b.png", "b.ppm", "b.exr", "b.pfm"];
    let files: Vec<String> = names.iter().map(|n| render_to(&dir, n)).collect();
    for a in &files {
        for b in &files {
            let o = rt(&["diff", "--json", "--max-rmse", "0", "--max-share-over", "0:0", a, b]);
            let out = String::from_utf8_lossy(&o.stdout);
            assert_eq!(o.status.code(), Some(0), "{a} against {b}: {out}{}", stderr(&o));
            assert!(out.contains("\"rmse\":0,") && out.contains("\"width\":24,\"height\":16"), "{out}");
        }
    }
    // A float image that differs is seen to differ: the bright render against a dimmer one.
    let dim = dir.arg("dim.test");
    std::fs::write(&dim, BRIGHT.replace("point 1 1 3 3 2.5 2", "point 1 1 3 0.3 0.25 0.2")).unwrap();
    let dim_pfm = dir.arg("dim.pfm");
    assert_eq!(rt(&["-q", "-o", &dim_pfm, &dim]).status.code(), Some(0));
    let o = rt(&["diff", "--max-rmse", "1", &dim_pfm, &files[2]]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stdout));
    // A cut PFM is an I/O error naming the file (status 2), not a panic.
    let cut = dir.arg("cut.pfm");
    let bytes = std::fs::read(&files[3]).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() - 1]).unwrap();
    let o = rt(&["diff", &cut, &files[0]]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!(
            "rt: cannot read image {cut}: the file holds less than the 4608 bytes of pixels of a 24x16 PFM\n"
        )
    );
}

/// The PFM reader takes both byte orders and grey `Pf` maps, and puts the top row first.
#[test]
fn pfm_reader_takes_both_byte_orders_and_grey() {
    // 1×2 grey, big-endian (positive scale): bottom row 0.25, top row 2.0.
    let mut grey = b"Pf\n1 2\n1.0\n".to_vec();
    grey.extend(0.25f32.to_be_bytes());
    grey.extend(2.0f32.to_be_bytes());
    let len = grey.len() as u64;
    let (w, h, rgb) = rt::image_io::read_pfm(&mut &grey[..], len).unwrap();
    assert_eq!((w, h, rgb), (1, 2, vec![2.0, 2.0, 2.0, 0.25, 0.25, 0.25]));
    // 2×1 colour, little-endian.
    let mut colour = b"PF 2 1 -1\n".to_vec();
    for v in [0.1f32, 0.2, 0.3, 4.0, 5.0, 6.0] {
        colour.extend(v.to_le_bytes());
    }
    let len = colour.len() as u64;
    assert_eq!(rt::image_io::read_pfm(&mut &colour[..], len).unwrap().2, vec![0.1, 0.2, 0.3, 4.0, 5.0, 6.0]);
    // Bad headers are refused before any pixel memory is taken.
    for (text, why) in [
        ("PF\n0 2\n-1\n", "PFM width `0` is not a whole number above 0"),
        ("PF\n2 2\n0\n", "PFM scale `0` is not a number other than 0 (its sign gives the byte order)"),
        ("PF\n100000 100000\n-1\n", "a 100000x100000 PFM is over the limit of 536870912 bytes of pixels"),
        ("PF\n2 2\n-1\n", "the file holds less than the 48 bytes of pixels of a 2x2 PFM"),
        ("PF\n2", "the PFM header ends early"),
    ] {
        let len = text.len() as u64;
        assert_eq!(rt::image_io::read_pfm(&mut text.as_bytes(), len).unwrap_err(), why, "{text:?}");
    }
}

#[test]
fn png_and_ppm_keep_the_course_truncation() {
    let dir = TempDir::new("png");
    let expected = rt::image_io::to_rgb8(&reference_pixels());
    for name in ["b.png", "b.ppm"] {
        let out = render_to(&dir, name);
        let (w, h, rgb) = rt::image_io::read_rgb8(Path::new(&out)).unwrap();
        assert_eq!((w, h), (24, 16));
        assert_eq!(rgb, expected, "{name}");
    }
    assert!(std::fs::read(dir.arg("b.ppm")).unwrap().starts_with(b"P6\n"));
}

#[test]
fn unknown_extensions_are_refused_before_any_work_everywhere() {
    let dir = TempDir::new("unknown");
    let scene = dir.arg("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let png = render_to(&dir, "a.png");
    let expected = |path: &str, ext: &str| {
        format!(
            "{path}: unsupported image type `.{ext}` (expected .png or .ppm for 8 bits, .exr or .pfm for linear float)"
        )
    };
    // Render.
    let jpg = dir.arg("x.jpg");
    let o = rt(&["-o", &jpg, &scene]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o), format!("rt: {}\n", expected(&jpg, "jpg")));
    // Heatmap: refused before the images are read (the second one does not exist).
    let heat = dir.arg("h.jpg");
    let o = rt(&["diff", &png, &dir.arg("missing.png"), "--heatmap", &heat]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o), format!("rt: heatmap: {}\n", expected(&heat, "jpg")));
    // Merge: refused before the parts are read (there are none), with merge's own types.
    let merged = dir.arg("m.tga");
    let o = rt(&["merge", "-o", &merged, &dir.arg("missing.part-1-of-2.png")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains(&format!("{merged}: rt merge writes .png or .ppm")), "{}", stderr(&o));
    assert_eq!(dir.names(), ["a.png", "bright.test", "s.test"]);
}

#[test]
fn heatmaps_follow_the_extension() {
    let dir = TempDir::new("heat");
    let a = render_to(&dir, "a.png");
    let ppm = dir.arg("h.ppm");
    let exr = dir.arg("h.exr");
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
    let dir = TempDir::new("merge");
    let scene = dir.arg("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    for k in ["1/2", "2/2"] {
        let o = rt(&["-q", "--tile", k, &scene]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let parts = [dir.arg("s.part-1-of-2.png"), dir.arg("s.part-2-of-2.png")];
    // And an unknown type, whose message offered .exr and .pfm (found by a hostile-input probe).
    for name in ["m.exr", "m.jpg"] {
        let out = dir.arg(name);
        let o = rt(&["merge", "-o", &out, &parts[0], &parts[1]]);
        assert_eq!(o.status.code(), Some(2));
        assert_eq!(
            stderr(&o),
            format!(
                "rt: {out}: rt merge writes .png or .ppm: partial images hold 8-bit pixels (render the \
                 whole image to get .exr or .pfm)\n"
            )
        );
    }
    let o = rt(&["merge", "-o", &dir.arg("m.ppm"), &parts[0], &parts[1]]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn the_output_folder_is_checked_before_the_render() {
    let dir = TempDir::new("folder");
    let scene = dir.arg("s.test");
    std::fs::write(&scene, BRIGHT).unwrap();
    let missing = dir.arg("no-such-folder/x.png");
    let o = rt(&["-o", &missing, &scene]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.starts_with(&format!("rt: {missing}: cannot write into folder {}: ", dir.arg("no-such-folder"))),
        "{err}"
    );
    let o = rt(&["-o", &dir.path().display().to_string(), &scene]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        format!("rt: {}: is a folder; name an image file (.png, .ppm, .exr or .pfm)\n", dir.path().display())
    );
    // Neither took render time: no summary, no image.
    assert!(o.stdout.is_empty());
    assert_eq!(dir.names(), ["s.test"]);
}
