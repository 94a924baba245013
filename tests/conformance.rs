//! Every course scene against its reference image.
//!
//! PNG references (the per-pixel median of three public renders): at most 0.5% of pixels may differ
//! by more than 16/255 in some channel. JPEG references (the course's own, lossy, blurred edges):
//! edge pixels (3×3 neighbourhood spanning more than the threshold in either image) are left out and
//! at most 0.5% of the rest may differ by more than 24/255. That threshold is calibrated on the
//! one scene with both kinds of reference: scene3.jpg against scene4-ambient.png (the same image,
//! rendered independently) differ on no non-edge pixel by more than 24/255, and
//! [`jpeg_threshold_is_calibrated`] checks that premise.

mod common;

use common::*;
use rt::compare::compare;
use rt::trace::stream::Engine;

struct Case {
    label: String,
    text: String,
    reference: &'static str,
}

fn cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for k in 1..=4 {
        cases.push(Case {
            label: format!("scene1 camera {k}"),
            text: with_camera(&scene_text("scene1"), k),
            reference: [
                "scene1-camera1.jpg",
                "scene1-camera2.jpg",
                "scene1-camera3.jpg",
                "scene1-camera4.jpg",
            ][k - 1],
        });
    }
    for k in 1..=3 {
        cases.push(Case {
            label: format!("scene2 camera {k}"),
            text: with_camera(&scene_text("scene2"), k),
            reference: ["scene2-camera1.jpg", "scene2-camera2.jpg", "scene2-camera3.jpg"][k - 1],
        });
    }
    cases.push(Case { label: "scene3".into(), text: scene_text("scene3"), reference: "scene3.jpg" });
    for name in [
        "scene4-ambient",
        "scene4-emission",
        "scene4-diffuse",
        "scene4-specular",
        "scene5",
        "scene6",
        "scene7",
    ] {
        let reference: &'static str = Box::leak(format!("{name}.png").into_boxed_str());
        cases.push(Case { label: name.into(), text: scene_text(name), reference });
    }
    cases
}

const PNG_THRESHOLD: u8 = 16;
const JPEG_THRESHOLD: u8 = 24;
const MAX_OVER: f64 = 0.005;

#[test]
fn every_scene_matches_its_reference() {
    let mut failures = Vec::new();
    println!(
        "{:<18} {:>9} {:>8} {:>9} {:>7} {:>8}",
        "scene", "threshold", "edges", "over", "rmse", "psnr dB"
    );
    for case in cases() {
        let scene = compile_text(&case.text);
        let ours = render_rgb8(&scene, Engine::Packet, 2);
        let path = conformance_dir().join("ref").join(case.reference);
        let (w, h, reference) = rt::image_io::read_rgb8(&path).expect("reference image");
        assert_eq!((w, h), (scene.width, scene.height), "{}: size", case.label);
        let jpeg = case.reference.ends_with(".jpg");
        let threshold = if jpeg { JPEG_THRESHOLD } else { PNG_THRESHOLD };
        let c = compare(&ours, &reference, w, h, threshold, jpeg);
        println!(
            "{:<18} {:>9} {:>7.2}% {:>8.3}% {:>7.2} {:>8.2}",
            case.label,
            threshold,
            100.0 * c.edges as f64 / (w * h) as f64,
            100.0 * c.over_fraction(),
            c.rmse,
            c.psnr()
        );
        if c.over_fraction() > MAX_OVER {
            failures.push(format!(
                "{}: {:.3}% of pixels over {threshold}",
                case.label,
                100.0 * c.over_fraction()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The JPEG tolerance is what separates the course's JPEG from an independent PNG render of the
/// same image: at 24/255 nothing but edges differs (and still 0.47% of pixels at 4/255).
#[test]
fn jpeg_threshold_is_calibrated() {
    let dir = conformance_dir().join("ref");
    let (w, h, jpeg) = rt::image_io::read_rgb8(&dir.join("scene3.jpg")).unwrap();
    let (_, _, png) = rt::image_io::read_rgb8(&dir.join("scene4-ambient.png")).unwrap();
    let at_24 = compare(&jpeg, &png, w, h, JPEG_THRESHOLD, true);
    let at_4 = compare(&jpeg, &png, w, h, 4, true);
    println!(
        "scene3.jpg vs scene4-ambient.png: {:.3}% over 24, {:.3}% over 4",
        100.0 * at_24.over_fraction(),
        100.0 * at_4.over_fraction()
    );
    assert!(at_24.over_fraction() < 0.0005);
}
