//! Many machines: `--tile K/N` and `--crop` render partial images, `rt merge` puts them together,
//! byte-identical to a single render; local GNU parallel jobs do the same as docs/distributed.md.

mod common;
use common::TempDir;

use std::path::Path;
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

fn rt(dir: &Path, args: &[&str]) -> Output {
    Command::new(RT).args(args).current_dir(dir).stdin(Stdio::null()).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ok(o: &Output) {
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(o));
}

/// Spheres, triangles, mirrors, an area light; a size that is not a multiple of the tile size.
const SCENE: &str = "size 53 37\ncamera 0 -4 3 0 0 0 0 1 0 50\nmaxdepth 3\n\
                     point 1 -2 4 0.8 0.8 0.8\narea -1 -1 4 0.5\nareasamples 4\n\
                     specular 0.4 0.4 0.4\nshininess 30\ndiffuse 0.2 0.6 0.3\n\
                     vertex -3 -3 0\nvertex 3 -3 0\nvertex 3 3 0\nvertex -3 3 0\ntri 0 1 2\ntri 0 2 3\n\
                     diffuse 0.7 0.2 0.2\npushTransform\ntranslate -0.8 0 0.6\nsphere 0 0 0 0.6\npopTransform\n\
                     output full.png\n";

fn setup(name: &str) -> TempDir {
    let dir = TempDir::new(name);
    std::fs::write(dir.path().join("s.test"), SCENE).unwrap();
    ok(&rt(dir.path(), &["-q", "s.test"]));
    dir
}

#[test]
fn bands_merge_to_the_single_render_byte_for_byte() {
    let dir = setup("bands");
    let full = dir.read("full.png");
    for n in [1u32, 2, 3, 5, 37] {
        let mut parts = Vec::new();
        for k in 1..=n {
            ok(&rt(dir.path(), &["-q", "--threads", "2", "--tile", &format!("{k}/{n}"), "s.test"]));
            parts.push(format!("full.part-{k}-of-{n}.png"));
        }
        let mut args = vec!["merge", "-o", "merged.png"];
        args.extend(parts.iter().map(String::as_str));
        // In any order.
        args[3..].reverse();
        ok(&rt(dir.path(), &args));
        assert!(dir.read("merged.png") == full, "{n} bands differ from the single render");
    }
    // And as PPM, identical to a PPM render.
    ok(&rt(dir.path(), &["-q", "-o", "full.ppm", "s.test"]));
    ok(&rt(dir.path(), &["merge", "-o", "merged.ppm", "full.part-1-of-2.png", "full.part-2-of-2.png"]));
    assert!(dir.read("merged.ppm") == dir.read("full.ppm"));
}

#[test]
fn crops_merge_to_the_single_render() {
    let dir = setup("crops");
    let rects = [[0, 0, 20, 17], [20, 0, 53, 17], [0, 17, 31, 37], [31, 17, 53, 37]];
    let mut names = Vec::new();
    for [x0, y0, x1, y1] in rects {
        let r = [x0, y0, x1, y1].map(|v: u32| v.to_string());
        let o = rt(dir.path(), &["-q", "--crop", &r[0], &r[1], &r[2], &r[3], "s.test"]);
        ok(&o);
        names.push(format!("full.crop-{x0}-{y0}-{x1}-{y1}.png"));
        let (w, h, _) = rt::image_io::read_rgb8(&dir.path().join(names.last().unwrap())).unwrap();
        assert_eq!((w, h), (x1 - x0, y1 - y0), "a partial image holds only its rectangle");
    }
    let mut args = vec!["merge", "-o", "merged.png"];
    args.extend(names.iter().map(String::as_str));
    ok(&rt(dir.path(), &args));
    assert!(dir.read("merged.png") == dir.read("full.png"));
    // -o names a partial image too.
    ok(&rt(dir.path(), &["-q", "--crop", "0", "0", "53", "37", "-o", "whole-crop.png", "s.test"]));
    ok(&rt(dir.path(), &["merge", "-o", "m2.png", "whole-crop.png"]));
    assert!(dir.read("m2.png") == dir.read("full.png"));
}

#[test]
fn merge_refuses_gaps_overlaps_strangers_and_plain_images() {
    let dir = setup("refuse");
    for k in 1..=3 {
        ok(&rt(dir.path(), &["-q", "--tile", &format!("{k}/3"), "s.test"]));
    }
    let merge = |parts: &[&str]| {
        let mut args = vec!["merge", "-o", "m.png"];
        args.extend(parts);
        let o = rt(dir.path(), &args);
        assert!(!dir.path().join("m.png").exists(), "no image from a bad merge");
        o
    };
    let o = merge(&["full.part-1-of-3.png", "full.part-3-of-3.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("uncovered (the first at (0, 12))"), "{}", stderr(&o));
    let o = merge(&[
        "full.part-1-of-3.png",
        "full.part-2-of-3.png",
        "full.part-2-of-3.png",
        "full.part-3-of-3.png",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("overlaps"), "{}", stderr(&o));
    let o = merge(&["full.part-1-of-3.png", "full.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("full.png: not a partial image"), "{}", stderr(&o));
    // A part of another scene (another area-light sample count).
    ok(&rt(dir.path(), &["-q", "--area-samples", "9", "--tile", "2/3", "-o", "other.png", "s.test"]));
    let o = merge(&["full.part-1-of-3.png", "other.png", "full.part-3-of-3.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("other.png is from another render"), "{}", stderr(&o));
    // A part of another size.
    std::fs::write(dir.path().join("t.test"), SCENE.replace("size 53 37", "size 53 38")).unwrap();
    ok(&rt(dir.path(), &["-q", "--tile", "2/3", "-o", "big.png", "t.test"]));
    let o = merge(&["full.part-1-of-3.png", "big.png", "full.part-3-of-3.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("full size 53x38, not 53x37"), "{}", stderr(&o));
}

/// A textured OBJ quad under a point light and an area light: every kind of input file.
const MODEL_SCENE: &str = "size 24 16\ncamera 0 0 6 0 0 0 0 1 0 40\npoint 1 1 4 0.8 0.8 0.8\n\
                           area -1 1 4 0.3\nambient 0.3 0.3 0.3\ndiffuse 0.5 0.5 0.5\n\
                           scale 2 2 1\nmodel t.ppm q.obj\noutput full.png\n";
const QUAD: &str =
    "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n";
const TEXTURE: &str = "P3\n2 2\n255\n255 0 0  0 255 0\n0 0 255  255 255 255\n";

#[test]
fn merge_refuses_parts_of_other_pixel_settings_or_input_files_and_says_which() {
    let dir = TempDir::new("recipe");
    let write = |name: &str, text: &str| std::fs::write(dir.path().join(name), text).unwrap();
    write("q.obj", QUAD);
    write("t.ppm", TEXTURE);
    write("m.test", MODEL_SCENE);
    ok(&rt(dir.path(), &["-q", "--tile", "1/2", "m.test"]));
    // Band 2 of another render, then merged with band 1 of the first.
    let merge_with_band_2 = |args: &[&str]| -> Output {
        let mut render = vec!["-q", "--tile", "2/2", "-o", "other.png"];
        render.extend(args);
        render.push("m.test");
        ok(&rt(dir.path(), &render));
        let o = rt(dir.path(), &["merge", "-o", "m.png", "full.part-1-of-2.png", "other.png"]);
        std::fs::remove_file(dir.path().join("other.png")).unwrap();
        o
    };
    let refused = |o: &Output, what: &str| {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
        let want = format!("other.png is from another render than full.part-1-of-2.png: {what}");
        assert!(stderr(o).contains(&want), "want `{want}` in: {}", stderr(o));
        assert!(!dir.path().join("m.png").exists(), "no image from a refused merge");
    };
    // The same settings and files merge (and settings that leave pixels alone do not matter).
    let o = merge_with_band_2(&["--threads", "1", "--engine", "scalar", "--bvh", "fastest"]);
    ok(&o);
    std::fs::remove_file(dir.path().join("m.png")).unwrap();
    // Each pixel-changing setting.
    refused(
        &merge_with_band_2(&["--intersection", "moller-trumbore"]),
        "setting intersection is \"moller-trumbore\", not \"watertight\"",
    );
    refused(&merge_with_band_2(&["--area-samples", "5"]), "setting area_samples is 5, not the scene's own");
    refused(&merge_with_band_2(&["--spp", "4"]), "setting spp is 4, not 1");
    // The f64 reference engine's image differs from the f32 engines' in the last bits.
    refused(&merge_with_band_2(&["--engine", "reference"]), "setting reference is true, not false");
    refused(
        &merge_with_band_2(&["--view", "0 0 7 0 0 0 0 1 0 40"]),
        "setting camera is {\"center\":[0.0,0.0,0.0],\"eye\":[0.0,0.0,7.0],\"fovy_deg\":40.0,\"up\":[0.0,1.0,0.0]}, not the scene's own",
    );
    // Each input file: the scene, the mesh, the texture, changed between the two renders.
    let changed = |name: &str, text: &str, what: &str| {
        write(name, text);
        let o = merge_with_band_2(&[]);
        refused(&o, &format!("input file {name} differs ({} bytes", text.len()));
        assert!(stderr(&o).contains(what), "{}", stderr(&o));
    };
    changed("m.test", &format!("{MODEL_SCENE}# a comment\n"), "digest");
    write("m.test", MODEL_SCENE);
    changed("q.obj", &QUAD.replace("v 1 1 0", "v 1 1.5 0"), "digest");
    write("q.obj", QUAD);
    changed("t.ppm", &TEXTURE.replace("255 0 0", "254 0 0"), "digest");
    write("t.ppm", TEXTURE);
    // Back as it was: the parts merge again, to the single render.
    ok(&merge_with_band_2(&[]));
    ok(&rt(dir.path(), &["-q", "m.test"]));
    assert!(dir.read("m.png") == dir.read("full.png"));
}

#[test]
fn bad_tiles_and_crops_are_usage_errors() {
    let dir = setup("badparts");
    for args in [
        &["--tile", "0/3", "s.test"][..],
        &["--tile", "4/3", "s.test"],
        &["--tile", "x", "s.test"],
        &["--tile", "1/38", "s.test"],
        &["--crop", "0", "0", "54", "10", "s.test"],
        &["--crop", "5", "5", "5", "10", "s.test"],
        &["--tile", "1/2", "-o", "part.ppm", "s.test"],
        &["--tile", "1/2", "--crop", "0", "0", "1", "1", "s.test"],
    ] {
        let o = rt(dir.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).is_empty());
    }
    let o = rt(dir.path(), &["--tile", "1/38", "s.test"]);
    assert!(stderr(&o).contains("s.test: tile 1/38: the image has only 37 rows"), "{}", stderr(&o));
}

#[test]
fn gnu_parallel_jobs_render_the_bands() {
    if Command::new("parallel").arg("--version").stdout(Stdio::null()).status().is_err() {
        // .ci/run installs it; say so rather than fail on a machine without it.
        eprintln!("GNU parallel is not installed; skipping");
        return;
    }
    let dir = setup("parallel");
    // As in docs/distributed.md, with local jobs instead of --sshlogin hosts.
    let o = Command::new("parallel")
        .args([
            "--will-cite",
            "--halt",
            "now,fail=1",
            "-j",
            "2",
            RT,
            "-q",
            "--threads",
            "1",
            "--tile",
            "{}/4",
            "s.test",
            ":::",
        ])
        .args(["1", "2", "3", "4"])
        .current_dir(dir.path())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    ok(&o);
    ok(&rt(
        dir.path(),
        &[
            "merge",
            "-o",
            "merged.png",
            "full.part-1-of-4.png",
            "full.part-2-of-4.png",
            "full.part-3-of-4.png",
            "full.part-4-of-4.png",
        ],
    ));
    assert!(dir.read("merged.png") == dir.read("full.png"));
}

#[test]
fn stats_json_quiet_and_no_bar_when_not_a_terminal() {
    let dir = setup("stats");
    let o = rt(dir.path(), &["--quiet", "--stats-json", "stats.json", "s.test"]);
    ok(&o);
    assert!(o.stdout.is_empty() && o.stderr.is_empty(), "quiet, and no bar on a pipe");
    let json = String::from_utf8(dir.read("stats.json")).unwrap();
    for key in [
        "\"output\":\"full.png\"",
        "\"width\":53",
        "\"height\":37",
        "\"part\":null",
        "\"seconds\":{\"parse\":",
        "\"bvh\":",
        "\"render\":",
        "\"write\":",
        "\"rays\":{\"primary\":1961,",
        "\"shadow\":",
        "\"reflection\":",
        "\"total\":",
        "\"mrays_per_s\":",
    ] {
        assert!(json.contains(key), "{key} in {json}");
    }
    // Not quiet: the summary line on stdout, still nothing on stderr (not a terminal).
    let o = rt(dir.path(), &["--tile", "1/2", "--stats-json", "part.json", "s.test"]);
    ok(&o);
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("full.part-1-of-2.png: "));
    let json = String::from_utf8(dir.read("part.json")).unwrap();
    assert!(json.contains("\"part\":{\"x0\":0,\"y0\":0,\"x1\":53,\"y1\":18}"), "{json}");
}

#[test]
fn help_covers_every_flag_and_command() {
    let o = rt(Path::new("."), &["--help"]);
    ok(&o);
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in [
        "--threads",
        "--output",
        "--quiet",
        "--engine",
        "--bvh",
        "--primary-packing",
        "--shadow-packing",
        "--reflection-packing",
        "--area-samples",
        "--tile",
        "--crop",
        "--stats-json",
        "bench",
        "merge",
    ] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    for flag in ["--tile", "--crop", "--stats-json", "rt merge", "--quiet", "--area-samples"] {
        assert!(readme.contains(flag), "README lacks {flag}");
    }
    let o = rt(Path::new("."), &["merge", "--help"]);
    ok(&o);
}
