//! `--camera N`, `--all-cameras` and `--view` through the `rt` binary: every course camera of
//! scene1 (4) and scene2 (3), the `camera` line and the `#camera` comment lines, rendered through
//! these options, matches its course JPEG with the tolerance of tests/conformance.rs.

mod common;

use common::{TempDir, conformance_dir};
use rt::compare::compare;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

/// The JPEG tolerance of tests/conformance.rs: edge pixels left out, at most 0.5% of the rest
/// over 24/255.
const JPEG_THRESHOLD: u8 = 24;
const MAX_OVER: f64 = 0.005;

fn rt(args: &[&str]) -> Output {
    Command::new(RT).args(args).stdin(Stdio::null()).output().expect("run rt")
}

fn ok(o: Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(o.status.code(), Some(0), "stdout:\n{out}\nstderr:\n{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn scene(name: &str) -> String {
    conformance_dir().join("scenes").join(format!("{name}.test")).display().to_string()
}

/// Share of non-edge pixels of `image` over the JPEG threshold against the course's `reference`.
fn over(image: &Path, reference: &str) -> f64 {
    let (w, h, ours) = rt::image_io::read_rgb8(image).expect("rendered image");
    let (rw, rh, theirs) = rt::image_io::read_rgb8(&conformance_dir().join("ref").join(reference)).unwrap();
    assert_eq!((w, h), (rw, rh), "{}: size", image.display());
    compare(&ours, &theirs, w, h, JPEG_THRESHOLD, true).over_fraction()
}

#[test]
fn all_cameras_of_scene1_match_the_course_images() {
    let dir = TempDir::new("scene1");
    let out = dir.join("scene1.png");
    let printed = ok(rt(&["--threads", "2", "--all-cameras", "-o", out.to_str().unwrap(), &scene("scene1")]));
    assert_eq!(printed.lines().count(), 4, "one summary line per camera:\n{printed}");
    for k in 1..=4 {
        let image = dir.join(format!("scene1.camera-{k}.png"));
        assert!(printed.contains(&format!("{}: 640x480", image.display())), "{printed}");
        let share = over(&image, &format!("scene1-camera{k}.jpg"));
        println!("scene1 camera {k}: {:.3}% over {JPEG_THRESHOLD}", 100.0 * share);
        assert!(share <= MAX_OVER, "scene1 camera {k}: {:.3}% of pixels over", 100.0 * share);
    }
    // Nothing but the four images.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 4);
}

#[test]
fn each_camera_of_scene2_by_number_matches_the_course_image() {
    let dir = TempDir::new("scene2");
    for k in 1..=3 {
        let image = dir.join(format!("cam{k}.png"));
        let n = k.to_string();
        ok(rt(&["--threads", "2", "--camera", &n, "-o", image.to_str().unwrap(), &scene("scene2")]));
        let share = over(&image, &format!("scene2-camera{k}.jpg"));
        println!("scene2 camera {k}: {:.3}% over {JPEG_THRESHOLD}", 100.0 * share);
        assert!(share <= MAX_OVER, "scene2 camera {k}: {:.3}% of pixels over", 100.0 * share);
    }
}

/// `--view` with the numbers of a `#camera` line renders what `--camera` does, byte for byte, and
/// the default is the scene's `camera` line.
#[test]
fn view_equals_the_numbered_camera_and_the_default_is_the_camera_line() {
    let dir = TempDir::new("view");
    let path = |name: &str| dir.join(name).display().to_string();
    let scene1 = scene("scene1");
    ok(rt(&["--view", "0 -3 3 0 0 0 0 1 0 30", "-o", &path("view.png"), &scene1]));
    ok(rt(&["--camera", "2", "-o", &path("two.png"), &scene1]));
    ok(rt(&["--camera", "4", "-o", &path("four.png"), &scene1]));
    ok(rt(&["-o", &path("default.png"), &scene1]));
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap();
    assert_eq!(read("view.png"), read("two.png"));
    assert_eq!(read("default.png"), read("four.png"));
    assert_ne!(read("default.png"), read("two.png"));
}

#[test]
fn a_camera_the_scene_lacks_is_refused_with_the_list() {
    let o = rt(&["--camera", "5", "-o", "/nonexistent/x.png", &scene("scene1")]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "rt: {}: --camera 5: the scene has 4 camera positions (`camera` and `#camera` lines 9, \
             10, 11, 12), numbered from 1 in file order\n",
            scene("scene1")
        )
    );
}

#[test]
fn a_bad_view_is_a_usage_error() {
    for (view, why) in [
        ("0 0 4 0 0 4 0 1 0 30", "eye and center are the same point (0 0 4)"),
        ("0 0 4 0 0 0 0 1 0", "expected the ten numbers of a camera line (eye, center, up, fovy), found 9"),
        ("0 0 4 0 0 0 0 1 0 x", "`x` is not a finite number"),
        ("0 0 4 0 0 0 0 0 1 30", "up (0 0 1) is parallel to the view direction from eye to center (0 0 -4)"),
    ] {
        let o = rt(&["--view", view, &scene("scene1")]);
        assert_eq!(o.status.code(), Some(2), "{view}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(&format!("invalid value '{view}' for '--view <CAMERA>': {why}")), "{err}");
    }
}

/// A `#camera` comment that would be a bad `camera` line is reported at its line when chosen, and
/// is otherwise only a comment; prose comments mentioning a camera are not cameras.
#[test]
fn a_bad_commented_camera_is_reported_at_its_line_when_chosen() {
    let dir = TempDir::new("bad");
    let file = dir.join("s.test");
    std::fs::write(
        &file,
        "size 8 6\n# camera positions follow\n#camera 0 0 5 0 0 5 0 1 0 45\ncamera 0 0 5 0 0 0 0 1 0 45\n\
         #camera 0 0 5 0 0 0 0 1 0 45 extra\nsphere 0 0 0 1\n",
    )
    .unwrap();
    let out = dir.join("o.png");
    let o = rt(&["--camera", "1", "-o", out.to_str().unwrap(), file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.starts_with(&format!(
            "{}:3: #camera: eye and center are the same point (0 0 5) (chosen with --camera 1)\n",
            file.display()
        )),
        "{err}"
    );
    assert!(!out.exists());
    let o = rt(&["--camera", "3", "-o", out.to_str().unwrap(), file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the scene has 2 camera positions"));
    ok(rt(&["--camera", "2", "-o", out.to_str().unwrap(), file.to_str().unwrap()]));
    // With --all-cameras, no --camera was given: the message says which camera it was.
    let o = rt(&["--all-cameras", "-o", out.to_str().unwrap(), file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.starts_with(&format!(
            "{}:3: #camera: eye and center are the same point (0 0 5) (camera 1, rendered by --all-cameras)\n",
            file.display()
        )),
        "{err}"
    );
}

/// `--all-cameras` with `--tile` and with `--crop`: each camera's parts are named
/// `<stem>.camera-N.part-K-of-M.png` (or `.crop-…`), and `rt merge` puts each camera's parts back
/// into that camera's whole image, byte for byte (at a quarter of the size, for speed).
#[test]
fn all_cameras_with_tiles_and_crops_merge_into_each_camera_image() {
    let dir = TempDir::new("parts");
    let path = |name: &str| dir.join(name).display().to_string();
    let scene1 = scene("scene1");
    let base = ["--threads", "2", "--all-cameras", "--scale", "0.25", "-o"];
    let run = |extra: &[&str]| {
        let mut args: Vec<String> = base.iter().map(|s| s.to_string()).collect();
        args.push(path("s.png"));
        args.extend(extra.iter().map(|s| s.to_string()));
        args.push(scene1.clone());
        ok(rt(&args.iter().map(String::as_str).collect::<Vec<_>>()))
    };
    run(&[]);
    let printed = run(&["--tile", "1/2"]) + &run(&["--tile", "2/2"]);
    let left = run(&["--crop", "0", "0", "70", "120"]);
    let right = run(&["--crop", "70", "0", "160", "120"]);
    for k in 1..=4 {
        for t in 1..=2 {
            let part = path(&format!("s.camera-{k}.part-{t}-of-2.png"));
            assert!(printed.contains(&format!("{part}: ")), "{part} in:\n{printed}");
        }
        assert!(left.contains(&path(&format!("s.camera-{k}.crop-0-0-70-120.png"))), "{left}");
        assert!(right.contains(&path(&format!("s.camera-{k}.crop-70-0-160-120.png"))), "{right}");
        let whole = rt::image_io::read_rgb8(&dir.join(format!("s.camera-{k}.png"))).unwrap();
        assert_eq!((whole.0, whole.1), (160, 120));
        for (name, parts) in [
            ("tiles", [format!("s.camera-{k}.part-1-of-2.png"), format!("s.camera-{k}.part-2-of-2.png")]),
            (
                "crops",
                [format!("s.camera-{k}.crop-0-0-70-120.png"), format!("s.camera-{k}.crop-70-0-160-120.png")],
            ),
        ] {
            let merged = path(&format!("m-{name}-{k}.png"));
            ok(rt(&["merge", "-o", &merged, &path(&parts[0]), &path(&parts[1])]));
            assert_eq!(rt::image_io::read_rgb8(Path::new(&merged)).unwrap(), whole, "camera {k}, {name}");
        }
    }
    // The cameras do look from different places.
    let read = |k: u32| rt::image_io::read_rgb8(&dir.join(format!("s.camera-{k}.png"))).unwrap().2;
    assert!((2..=4).all(|k| read(k) != read(1)));
}
