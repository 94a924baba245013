//! The `rt` binary end to end: what it writes, prints and exits with, on good and bad input.

mod common;
use common::TempDir;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const RT: &str = env!("CARGO_BIN_EXE_rt");

/// Runs `rt args…` in `dir`.
fn rt(dir: &Path, args: &[&str]) -> Output {
    Command::new(RT).args(args).current_dir(dir).stdin(Stdio::null()).output().expect("run rt")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_status(o: &Output, code: i32) {
    assert_eq!(o.status.code(), Some(code), "exit status\nstdout:\n{}\nstderr:\n{}", stdout(o), stderr(o));
}

const GOOD: &str = "size 8 6\n\
                    camera 0 0 5 0 0 0 0 1 0 45\n\
                    diffuse 0.8 0.3 0.1\n\
                    point 2 2 4 1 1 1\n\
                    sphere 0 0 0 1\n\
                    output out.png\n";

/// A scene with shadows, mirrors, triangles and a size that is not a multiple of the tile size.
const RICHER: &str = "size 37 23\n\
                      camera 0 -4 3 0 0 0 0 1 0 50\n\
                      maxdepth 4\n\
                      point 1 -2 4 0.8 0.8 0.8\n\
                      directional 0 0 1 0.2 0.2 0.3\n\
                      specular 0.5 0.5 0.5\n\
                      shininess 30\n\
                      diffuse 0.2 0.6 0.3\n\
                      vertex -3 -3 0\nvertex 3 -3 0\nvertex 3 3 0\nvertex -3 3 0\n\
                      tri 0 1 2\ntri 0 2 3\n\
                      diffuse 0.7 0.2 0.2\n\
                      pushTransform\ntranslate -0.8 0 0.6\nsphere 0 0 0 0.6\npopTransform\n\
                      pushTransform\ntranslate 0.8 0.3 0.5\nscale 1 0.5 1\nsphere 0 0 0 0.5\npopTransform\n\
                      output threads.png\n";

#[test]
fn good_scene_renders_a_png_next_to_the_scene() {
    let dir = TempDir::new("good");
    std::fs::create_dir(dir.path().join("scenes")).unwrap();
    dir.write("scenes/tiny.test", GOOD);
    // Run from the parent folder: `output` is relative to the scene file, not the working folder.
    let o = rt(dir.path(), &["scenes/tiny.test"]);
    assert_status(&o, 0);
    let png = dir.path().join("scenes/out.png");
    let (w, h, pixels) = rt::image_io::read_rgb8(&png).expect("decode out.png");
    assert_eq!((w, h), (8, 6));
    assert_eq!(pixels.len(), 8 * 6 * 3);
    assert!(pixels.iter().any(|&c| c > 0), "the sphere is lit");
    assert!(!dir.path().join("out.png").exists());
    assert!(stderr(&o).is_empty(), "stderr: {}", stderr(&o));
    // The PNG signature, not just any file `image` can guess.
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(dir.names(), ["scenes"]);
    let scenes: Vec<_> = std::fs::read_dir(dir.path().join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(scenes.len(), 2, "only the scene and its image: {scenes:?}");
}

#[test]
fn summary_line_names_the_image_and_its_size() {
    let dir = TempDir::new("summary");
    dir.write("tiny.test", GOOD);
    let o = rt(dir.path(), &["tiny.test"]);
    assert_status(&o, 0);
    let out = stdout(&o);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 1, "one summary line: {out:?}");
    assert!(lines[0].starts_with("out.png: 8x6, "), "{out:?}");
    assert!(lines[0].contains("0 triangles, 1 sphere;"), "{out:?}");
    assert!(lines[0].contains("48 primary"), "one primary ray per pixel: {out:?}");
}

#[test]
fn quiet_prints_nothing() {
    let dir = TempDir::new("quiet");
    dir.write("tiny.test", GOOD);
    for flag in ["--quiet", "-q"] {
        let _ = std::fs::remove_file(dir.path().join("out.png"));
        let o = rt(dir.path(), &[flag, "tiny.test"]);
        assert_status(&o, 0);
        assert_eq!(stdout(&o), "", "{flag}");
        assert_eq!(stderr(&o), "", "{flag}");
        assert!(dir.path().join("out.png").exists(), "{flag} still renders");
    }
}

#[test]
fn output_flag_writes_a_binary_ppm() {
    let dir = TempDir::new("ppm");
    dir.write("tiny.test", GOOD);
    let o = rt(dir.path(), &["-o", "other.ppm", "tiny.test"]);
    assert_status(&o, 0);
    assert!(stdout(&o).starts_with("other.ppm: 8x6"), "{}", stdout(&o));
    assert!(!dir.path().join("out.png").exists(), "-o replaces the scene's output");
    let ppm = dir.path().join("other.ppm");
    let bytes = std::fs::read(&ppm).expect("other.ppm written");
    // Binary PPM (P6), not PAM (P7) or plain PPM (P3).
    let (w, h, maxval, data) = parse_p6(&bytes).unwrap_or_else(|| {
        panic!("not a binary PPM: {:?}", String::from_utf8_lossy(&bytes[..bytes.len().min(64)]))
    });
    assert_eq!((w, h, maxval), (8, 6, 255));
    assert_eq!(data.len(), 8 * 6 * 3);
    // Same pixels as the PNG render.
    let (w, h, from_ppm) = rt::image_io::read_rgb8(&ppm).expect("decode ppm");
    assert_eq!((w, h), (8, 6));
    assert_eq!(data, &from_ppm[..]);
    assert_status(&rt(dir.path(), &["--output", "again.png", "tiny.test"]), 0);
    let (_, _, from_png) = rt::image_io::read_rgb8(&dir.path().join("again.png")).unwrap();
    assert_eq!(from_ppm, from_png);
    dir.assert_no_temporaries();
}

/// Splits a binary PPM into (width, height, maxval, pixel bytes): the magic `P6`, three decimal
/// numbers each after white space, then exactly one white-space byte before the samples.
fn parse_p6(bytes: &[u8]) -> Option<(u32, u32, u32, &[u8])> {
    let mut rest = bytes.strip_prefix(b"P6")?;
    let mut numbers = [0u32; 3];
    for n in &mut numbers {
        let start = rest.iter().position(|b| !b.is_ascii_whitespace())?;
        if start == 0 {
            return None;
        }
        rest = &rest[start..];
        let len = rest.iter().position(|b| !b.is_ascii_digit())?;
        *n = std::str::from_utf8(&rest[..len]).ok()?.parse().ok()?;
        rest = &rest[len..];
    }
    if !rest.first()?.is_ascii_whitespace() {
        return None;
    }
    Some((numbers[0], numbers[1], numbers[2], &rest[1..]))
}

const BAD: &str = "size 8 6\n\
                   # a comment line\n\
                   camera 0 0 5 0 0 0 0 1 0 45\n\
                   sphere 0 0 0 x\n\
                   \n\
                   frobnicate\n\
                   tri 0 1 2\n\
                   output out.png\n";

#[test]
fn scene_errors_exit_2_and_list_every_error() {
    let dir = TempDir::new("errors");
    dir.write("bad.test", BAD);
    let o = rt(dir.path(), &["bad.test"]);
    assert_status(&o, 2);
    assert_eq!(stdout(&o), "", "no summary for a failed render");
    assert_eq!(
        stderr(&o),
        "bad.test:4: sphere: parameter 4 (radius) `x` is not a number\n\
         bad.test:6: frobnicate: unknown command\n\
         bad.test:7: tri: vertex index 0 is not defined yet (none so far)\n\
         rt: 3 errors in bad.test; no image written\n"
    );
    assert_eq!(dir.names(), ["bad.test"], "no image, no temporary");
}

#[test]
fn file_level_errors_exit_2() {
    let dir = TempDir::new("nosize");
    dir.write("nosize.test", "camera 0 0 5 0 0 0 0 1 0 45\n");
    let o = rt(dir.path(), &["nosize.test"]);
    assert_status(&o, 2);
    assert_eq!(
        stderr(&o),
        "nosize.test: no `size w h` command\nrt: 1 error in nosize.test; no image written\n"
    );
    assert_eq!(dir.names(), ["nosize.test"]);
}

#[test]
fn missing_scene_file_exits_2_naming_the_path() {
    let dir = TempDir::new("missing");
    let o = rt(dir.path(), &["no-such.test"]);
    assert_status(&o, 2);
    let err = stderr(&o);
    assert!(err.starts_with("rt: cannot read scene file no-such.test: "), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    // The cause appears once, not repeated by the error chain.
    assert_eq!(err.matches("no-such.test").count(), 1, "{err}");
    assert!(dir.names().is_empty());
}

#[test]
fn directory_as_scene_exits_2_naming_the_path() {
    let dir = TempDir::new("dirscene");
    std::fs::create_dir(dir.path().join("folder.test")).unwrap();
    let o = rt(dir.path(), &["folder.test"]);
    assert_status(&o, 2);
    let err = stderr(&o);
    assert!(err.starts_with("rt: cannot read scene file folder.test: "), "{err}");
    assert_eq!(err.matches("folder.test").count(), 1, "{err}");
}

#[test]
fn no_scene_argument_is_a_usage_error() {
    let dir = TempDir::new("noarg");
    let o = rt(dir.path(), &[]);
    assert_status(&o, 2);
    assert!(stderr(&o).contains("no scene file given"), "{}", stderr(&o));
    assert!(stderr(&o).contains("Usage:"), "{}", stderr(&o));
}

#[test]
fn bad_scene_leaves_an_existing_image_untouched() {
    let dir = TempDir::new("untouched");
    dir.write("bad.test", BAD);
    let old = b"not really a png, but it was here first".to_vec();
    std::fs::write(dir.path().join("out.png"), &old).unwrap();
    let o = rt(dir.path(), &["bad.test"]);
    assert_status(&o, 2);
    assert_eq!(std::fs::read(dir.path().join("out.png")).unwrap(), old);
    dir.assert_no_temporaries();
    assert_eq!(dir.names(), ["bad.test", "out.png"]);
}

#[test]
fn good_render_replaces_the_image_and_leaves_no_temporary() {
    let dir = TempDir::new("replace");
    dir.write("tiny.test", GOOD);
    std::fs::write(dir.path().join("out.png"), b"old").unwrap();
    assert_status(&rt(dir.path(), &["tiny.test"]), 0);
    let (w, h, _) = rt::image_io::read_rgb8(&dir.path().join("out.png")).expect("new image");
    assert_eq!((w, h), (8, 6));
    dir.assert_no_temporaries();
    assert_eq!(dir.names(), ["out.png", "tiny.test"]);
}

/// Runs rt, killing it and failing if it takes longer than `limit`.
fn rt_within(dir: &Path, args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(RT)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run rt");
    let start = Instant::now();
    while child.try_wait().expect("wait for rt").is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("rt {args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.wait_with_output().expect("rt output")
}

#[test]
fn unsupported_output_extension_fails_before_rendering() {
    let dir = TempDir::new("bmp");
    // A scene that takes seconds to render on one thread (2000x2000, 8 lights, mirrors): the
    // error must come long before a render could finish.
    let mut scene =
        String::from("size 2000 2000\ncamera 0 0 5 0 0 0 0 1 0 45\nmaxdepth 8\nspecular 0.9 0.9 0.9\n");
    for i in 1..=8 {
        scene += &format!("point {i} 3 3 0.1 0.1 0.1\n");
    }
    for x in -2..=2 {
        for y in -2..=2 {
            scene += &format!("sphere {x} {y} 0 0.6\n");
        }
    }
    scene += "output out.bmp\n";
    dir.write("slow.test", &scene);
    let o = rt_within(dir.path(), &["--threads", "1", "slow.test"], Duration::from_millis(1500));
    assert_status(&o, 2);
    assert_eq!(stdout(&o), "");
    let err = stderr(&o);
    assert!(err.contains("out.bmp"), "{err}");
    assert!(err.contains(".png") && err.contains(".ppm"), "{err}");
    assert_eq!(dir.names(), ["slow.test"]);

    // The same through -o.
    dir.write("tiny.test", GOOD);
    let o = rt(dir.path(), &["-o", "x.jpg", "tiny.test"]);
    assert_status(&o, 2);
    assert!(stderr(&o).contains("x.jpg"), "{}", stderr(&o));
    assert!(!dir.path().join("x.jpg").exists());
    assert!(!dir.path().join("out.png").exists());
}

#[test]
fn thread_count_does_not_change_the_image() {
    let dir = TempDir::new("threads");
    dir.write("scene.test", RICHER);
    assert_status(&rt(dir.path(), &["--threads", "1", "-o", "one.png", "scene.test"]), 0);
    assert_status(&rt(dir.path(), &["--threads", "2", "-o", "two.png", "scene.test"]), 0);
    assert_status(&rt(dir.path(), &["-t", "3", "-o", "three.ppm", "scene.test"]), 0);
    let one = std::fs::read(dir.path().join("one.png")).unwrap();
    let two = std::fs::read(dir.path().join("two.png")).unwrap();
    assert!(one == two, "--threads 1 and --threads 2 differ");
    let (w, h, a) = rt::image_io::read_rgb8(&dir.path().join("one.png")).unwrap();
    let (_, _, c) = rt::image_io::read_rgb8(&dir.path().join("three.ppm")).unwrap();
    assert_eq!((w, h), (37, 23));
    assert_eq!(a, c, "--threads 3");
    // Not a blank image: the test would pass trivially on one.
    let distinct: std::collections::HashSet<_> = a.chunks(3).collect();
    assert!(distinct.len() > 10, "{} distinct colours", distinct.len());
}

#[test]
fn help_lists_the_options() {
    let dir = TempDir::new("help");
    let o = rt(dir.path(), &["--help"]);
    assert_status(&o, 0);
    let out = stdout(&o);
    for option in ["--threads", "--output", "--quiet"] {
        assert!(out.contains(option), "--help lacks {option}:\n{out}");
    }
}

#[test]
fn unknown_option_is_a_usage_error() {
    let dir = TempDir::new("badflag");
    dir.write("tiny.test", GOOD);
    let o = rt(dir.path(), &["--frobnicate", "tiny.test"]);
    assert_status(&o, 2);
    assert!(!dir.path().join("out.png").exists());
}
