//! What users reach for on the command line: several scenes in one call, previews, --version,
//! --stats-json, shell completions and the man page, and every example command of `rt --help`
//! and the README.

mod common;

use common::TempDir;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

fn rt_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(RT).args(args).current_dir(dir).stdin(Stdio::null()).output().expect("run rt")
}

fn out(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scene(size: &str, output: &str) -> String {
    format!(
        "size {size}\noutput {output}\ncamera 0 0 5 0 0 0 0 1 0 45\npoint 2 2 4 1 1 1\ndiffuse 0.8 0.3 0.1\nsphere 0 0 0 1\n"
    )
}

#[test]
fn several_scenes_render_in_turn_one_line_each() {
    let dir = TempDir::new("several");
    dir.write("a.test", scene("8 6", "a.png"));
    dir.write("b.test", scene("10 4", "b.ppm"));
    let o = rt_in(dir.path(), &["--threads", "2", "a.test", "b.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let text = out(&o);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(lines[0].starts_with("a.png: 8x6, 0 triangles, 1 sphere; "), "{text}");
    assert!(lines[1].starts_with("b.ppm: 10x4, 0 triangles, 1 sphere; "), "{text}");
    assert!(dir.join("a.png").is_file() && dir.join("b.ppm").is_file());
}

#[test]
fn a_bad_scene_among_several_is_reported_and_the_others_rendered() {
    let dir = TempDir::new("bad-among");
    dir.write("a.test", scene("8 6", "a.png"));
    dir.write("bad.test", "size 8 6\nsphere 0 0 0 1\n");
    dir.write("c.test", scene("8 6", "c.png"));
    let o = rt_in(dir.path(), &["-q", "a.test", "bad.test", "c.test"]);
    assert_eq!(o.status.code(), Some(2), "bad input: status 2");
    assert_eq!(
        err(&o),
        "bad.test: no `camera eye center up fovy` command\nrt: 1 error in bad.test; no image written\n\
         rt: 1 of 3 scenes failed\n"
    );
    assert!(dir.join("a.png").is_file() && dir.join("c.png").is_file());
}

#[test]
fn one_output_name_for_several_scenes_is_a_usage_error() {
    let dir = TempDir::new("one-o");
    dir.write("a.test", scene("8 6", "a.png"));
    dir.write("b.test", scene("8 6", "b.png"));
    let o = rt_in(dir.path(), &["-o", "x.png", "a.test", "b.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err(&o).starts_with("error: -o names one image; with several scenes each goes to its own `output`\n")
    );
    assert!(!dir.join("a.png").exists() && !dir.join("x.png").exists());
}

#[test]
fn size_renders_what_the_scene_would_at_that_size() {
    let dir = TempDir::new("size");
    dir.write("full.test", scene("40 30", "full.png"));
    dir.write("small.test", scene("16 12", "small.png"));
    let o = rt_in(dir.path(), &["--size", "16", "12", "-o", "preview.png", "full.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    assert!(out(&o).starts_with("preview.png: 16x12, "), "{}", out(&o));
    let o = rt_in(dir.path(), &["-q", "small.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap();
    assert_eq!(read("preview.png"), read("small.png"));
    // --scale 0.4 of 40x30 is 16x12 too.
    let o = rt_in(dir.path(), &["-q", "--scale", "0.4", "-o", "scaled.png", "full.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    assert_eq!(read("scaled.png"), read("small.png"));
}

#[test]
fn scaled_tiles_merge_into_the_scaled_image() {
    let dir = TempDir::new("scale-merge");
    dir.write("s.test", scene("40 30", "s.png"));
    for args in [
        &["-q", "--scale", "0.5", "-o", "whole.png", "s.test"][..],
        &["-q", "--scale", "0.5", "--tile", "1/2", "s.test"][..],
        &["-q", "--scale", "0.5", "--tile", "2/2", "s.test"][..],
        &["merge", "-o", "merged.png", "s.part-1-of-2.png", "s.part-2-of-2.png"][..],
    ] {
        let o = rt_in(dir.path(), args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", err(&o));
    }
    let (w, h, whole) = rt::image_io::read_rgb8(&dir.join("whole.png")).unwrap();
    assert_eq!((w, h), (20, 15));
    assert_eq!(rt::image_io::read_rgb8(&dir.join("merged.png")).unwrap().2, whole);
    // A part of another resolution is refused.
    let o = rt_in(dir.path(), &["-q", "--tile", "2/2", "-o", "full-2.png", "s.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let o = rt_in(dir.path(), &["merge", "-o", "bad.png", "s.part-1-of-2.png", "full-2.png"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("full size 40x30, not 20x15"), "{}", err(&o));
}

#[test]
fn bad_previews_are_refused() {
    let dir = TempDir::new("bad-scale");
    dir.write("s.test", scene("40 30", "s.png"));
    let o = rt_in(dir.path(), &["--scale", "0", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).contains("expected a factor above 0, such as 0.25, found `0`"), "{}", err(&o));
    let o = rt_in(dir.path(), &["--scale", "1e4", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        err(&o),
        "rt: s.test: a 400000x300000 image (--scale 10000 of 40x30) is over the limit of 268435456 pixels\n"
    );
    let o = rt_in(dir.path(), &["--size", "0", "5", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    let o = rt_in(dir.path(), &["--size", "8", "6", "--scale", "2", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "nothing written");
}

#[test]
fn version_names_the_commit_and_the_features() {
    let o = rt_in(Path::new("."), &["--version"]);
    assert_eq!(o.status.code(), Some(0));
    let text = out(&o);
    let features = if cfg!(feature = "embree") { "embree" } else { "none" };
    let expected_start = format!("rt {} (commit ", env!("CARGO_PKG_VERSION"));
    assert!(text.starts_with(&expected_start), "{text}");
    assert!(text.contains(&format!("; features: {features}; compiled for: ")), "{text}");
    assert!(text.contains("avx2") && text.contains("fma"), "the x86-64-v3 build: {text}");
    assert!(text.contains("packet kernels also compiled for avx512, run with RT_ISA=avx512"), "{text}");
    // In a git checkout, the commit is HEAD's.
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let commit = text.split("(commit ").nth(1).and_then(|r| r.split(';').next()).unwrap();
    match head {
        Some(head) => assert_eq!(commit, head),
        None => assert_eq!(commit, "unknown"),
    }
}

#[test]
fn stats_json_carries_build_machine_scene_and_settings() {
    let dir = TempDir::new("stats");
    dir.write("a.test", scene("8 6", "a.png"));
    let o = rt_in(
        dir.path(),
        &[
            "--stats-json",
            "-",
            "--threads",
            "1",
            "--spp",
            "2",
            "--view",
            "0 0 6 0 0 0 0 1 0 40",
            "--scale",
            "2",
            "a.test",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let json = out(&o);
    assert_eq!(json.lines().count(), 1, "only the JSON on stdout: {json}");
    let v: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    let rt = &v["rt"];
    assert_eq!(rt["version"], env!("CARGO_PKG_VERSION"));
    assert!(rt["commit"].as_str().is_some_and(|c| c.len() == 12 || c == "unknown"), "{rt}");
    let features: Vec<&str> = if cfg!(feature = "embree") { vec!["embree"] } else { vec![] };
    assert_eq!(rt["features"], serde_json::json!(features));
    assert_eq!(rt["isa"]["compiled"], serde_json::json!(["sse4.2", "avx", "avx2", "fma"]));
    assert!(rt["isa"]["cpu"].as_array().is_some_and(|a| a.contains(&"avx2".into())), "{rt}");
    assert!(rt["cores"].as_u64().is_some_and(|n| n >= 1) && rt.get("cpu_model").is_some(), "{rt}");
    assert_eq!(v["scene"], "a.test");
    assert_eq!(
        v["settings"],
        serde_json::json!({
            "threads": 1, "engine": "packet", "bvh": "auto", "bvh_preset": "medium",
            "expected_rays": 16 * 12 * 2 * 2, "intersection": "watertight", "instancing": "off",
            "packing": { "primary": "group", "shadow": "group", "reflection": "group" },
            "object_culling": false, "spp": 2, "area_samples": 16, "area_sampling": "fixed", "max_depth": 5,
            "resolution": { "scale": 2.0 }, "tile_size": 32,
            "camera": { "number": null, "view": true, "eye": [0.0, 0.0, 6.0], "center": [0.0, 0.0, 0.0],
                        "up": [0.0, 1.0, 0.0], "fovy": 40.0 },
        })
    );
    assert_eq!(
        (v["output"].as_str(), v["width"].as_u64(), v["height"].as_u64()),
        (Some("a.png"), Some(16), Some(12))
    );
    assert_eq!(v["rays"]["primary"], 16 * 12 * 2);
    let memory = &v["memory"];
    let stage = |name: &str| memory[name].as_u64().unwrap_or(0);
    let (parse, compile, render) =
        (stage("peak_rss_parse"), stage("peak_rss_compile"), stage("peak_rss_render"));
    assert!(parse > 1 << 20 && parse <= compile && compile <= render, "{memory}");
    // One primitive: its bytes are all the traversal's.
    assert!(stage("trace_bytes") > 0, "{memory}");
    assert_eq!(memory["bytes_per_primitive"].as_f64(), Some(stage("trace_bytes") as f64), "{memory}");
    // To a file, the summary line stays on stdout.
    let o = rt_in(dir.path(), &["--stats-json", "s.json", "a.test"]);
    assert_eq!(out(&o).lines().count(), 1);
    let file = std::fs::read_to_string(dir.join("s.json")).unwrap();
    assert!(file.starts_with("{\"rt\":{") && file.ends_with("}\n") && file.lines().count() == 1, "{file}");
}

/// A scene of `n` triangles in a row (the preset `--bvh auto` picks depends on the ray bound per
/// primitive; scenes under 4096 primitives always get medium), lit by one point light.
fn triangles_scene(n: usize) -> String {
    let mut text = String::from(
        "size 160 100\noutput t.png\ncamera 0 0 8 0 0 0 0 1 0 45\npoint 0 0 9 1 1 1\ndiffuse .5 .5 .5\n",
    );
    for i in 0..n {
        let x = i as f32 * 1e-3 - 2.5;
        text += &format!("vertex {x} 0 0\nvertex {} 0 0\nvertex {x} 1 0\n", x + 1e-3);
    }
    for i in 0..n {
        text += &format!("tri {} {} {}\n", 3 * i, 3 * i + 1, 3 * i + 2);
    }
    text
}

#[test]
fn bvh_auto_picks_the_preset_from_the_ray_bound_per_primitive() {
    let dir = TempDir::new("auto");
    dir.write("t.test", triangles_scene(5000));
    let picked = |args: &[&str]| {
        let mut all = vec!["--stats-json", "-", "-q", "--threads", "1"];
        all.extend_from_slice(args);
        all.push("t.test");
        let o = rt_in(dir.path(), &all);
        assert_eq!(o.status.code(), Some(0), "{}", err(&o));
        let v: serde_json::Value = serde_json::from_str(&out(&o)).expect("JSON");
        let s = &v["settings"];
        (
            s["bvh"].as_str().unwrap().to_string(),
            s["bvh_preset"].as_str().unwrap().to_string(),
            s["expected_rays"].as_u64().unwrap(),
        )
    };
    let auto = |preset: &str, rays: u64| ("auto".to_string(), preset.to_string(), rays);
    // 160 × 100 pixels, a primary and a shadow ray each: 32000 rays, 6.4 per triangle.
    assert_eq!(picked(&[]), auto("very-fast", 32_000));
    // A preview at a tenth of the pixels: 0.64 per triangle.
    assert_eq!(picked(&["--size", "40", "40"]), auto("very-fast", 3_200));
    // A band of a quarter of the rows: 1.6 per triangle.
    assert_eq!(picked(&["--tile", "1/4"]), auto("very-fast", 8_000));
    // 8 samples per pixel: 51.2 per triangle (fast from 16).
    assert_eq!(picked(&["--spp", "8"]), auto("fast", 256_000));
    // 81 samples per pixel: 518.4 per triangle (medium from 512).
    assert_eq!(picked(&["--spp", "81"]), auto("medium", 2_592_000));
    // A preset asked for is built whatever the work.
    assert_eq!(picked(&["--bvh", "slow"]), ("slow".to_string(), "slow".to_string(), 32_000));
    // Below 4096 primitives the build is cheap whatever the preset: medium.
    dir.write("t.test", triangles_scene(4000));
    assert_eq!(picked(&["--size", "40", "40"]), auto("medium", 3_200));
}

/// The example commands of `rt --help`, `rt merge --help` and README.md: each `rt …` line of the
/// help's examples and of the README's shell blocks, without its trailing `# comment`.
fn example_commands() -> Vec<String> {
    let mut commands = Vec::new();
    for args in [&["--help"][..], &["merge", "--help"][..]] {
        let help = out(&rt_in(Path::new("."), args));
        let examples = help.split_once("Example").map(|(_, e)| e).unwrap_or_default();
        commands.extend(examples.lines().map(str::trim).filter(|l| l.starts_with("rt ")).map(String::from));
    }
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let mut in_shell = false;
    for line in readme.lines() {
        if line.starts_with("```") {
            in_shell = line == "```sh";
        } else if in_shell && line.starts_with("rt ") && !line.contains("[OPTIONS]") {
            commands.push(line.to_string());
        }
    }
    commands
        .into_iter()
        .map(|c| match c.find(" #") {
            Some(i) => c[..i].trim_end().to_string(),
            None => c,
        })
        .collect()
}

/// Splits a command line on spaces, keeping "double-quoted" words whole.
fn words(command: &str) -> Vec<String> {
    let mut words = Vec::new();
    let (mut word, mut quoted, mut any) = (String::new(), false, false);
    for c in command.chars() {
        match c {
            '"' => (quoted, any) = (!quoted, true),
            ' ' if !quoted => {
                if any {
                    words.push(std::mem::take(&mut word));
                }
                any = false;
            }
            c => (word, any) = (word + &c.to_string(), true),
        }
    }
    if any {
        words.push(word);
    }
    words
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else if !entry.file_name().to_string_lossy().ends_with(".png") || from.ends_with("assets") {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Every example command runs and succeeds, in a folder holding copies of scenes/ and the course
/// scenes and a `scene.test` with four camera positions. So that the suite stays quick, shipped
/// scenes render at a tenth of their size (`--scale 0.1`, or a tenth of a `--size` or `--scale`), benches
/// take one repeat and a 20,000-triangle mesh; `--embree` examples run only in an Embree build.
#[test]
fn every_example_in_help_and_readme_runs() {
    let dir = TempDir::new("examples");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    copy_dir(&root.join("scenes"), &dir.join("scenes"));
    copy_dir(&root.join("tests/conformance/scenes"), &dir.join("tests/conformance/scenes"));
    let mut text = scene("640 480", "scene.png");
    text.push_str(
        "#camera 0 0 6 0 0 0 0 1 0 45\n#camera 3 0 4 0 0 0 0 1 0 45\n#camera 0 3 4 0 0 0 0 0 1 45\n",
    );
    dir.write("scene.test", &text);
    // What the examples compare and merge.
    for (args, what) in [
        (&["-q", "-o", "a.png", "scene.test"][..], "a.png"),
        (&["-q", "-o", "reference.png", "scene.test"][..], "reference.png"),
    ] {
        assert_eq!(rt_in(dir.path(), args).status.code(), Some(0), "{what}");
    }
    let commands = example_commands();
    assert!(commands.len() >= 30, "found only {} examples: {commands:?}", commands.len());
    for command in &commands {
        let mut args = words(command);
        assert_eq!(args.remove(0), "rt");
        if args.iter().any(|a| a == "--embree") && !cfg!(feature = "embree") {
            continue;
        }
        let redirect = args.iter().position(|a| a == ">").map(|i| {
            let target = args.split_off(i);
            Path::new(&target[1]).file_name().unwrap().to_owned()
        });
        let shipped = args.iter().any(|a| a.starts_with("scenes/") || a.starts_with("tests/"));
        if args.first().map(String::as_str) == Some("bench") {
            if !args.iter().any(|a| a == "--repeats") {
                args.extend(["--repeats".to_string(), "1".to_string()]);
            }
            if let Some(i) = args.iter().position(|a| a == "--mesh") {
                args[i + 1] = "20000".to_string();
            }
        } else if shipped && !["merge", "diff", "completions", "man"].contains(&args[0].as_str()) {
            let size = args.iter().position(|a| a == "--size");
            let scale = args.iter().position(|a| a == "--scale");
            match (size, scale) {
                (Some(i), _) => {
                    for k in [i + 1, i + 2] {
                        args[k] = (args[k].parse::<u32>().unwrap() / 10).to_string();
                    }
                }
                (None, Some(i)) => args[i + 1] = (args[i + 1].parse::<f64>().unwrap() / 10.0).to_string(),
                (None, None) => args.extend(["--scale".to_string(), "0.1".to_string()]),
            }
        }
        if args.first().map(String::as_str) == Some("merge") {
            for k in 1..=4 {
                let band = format!("{k}/4");
                assert_eq!(rt_in(dir.path(), &["-q", "--tile", &band, "scene.test"]).status.code(), Some(0));
            }
            // The shell's glob.
            if let Some(i) = args.iter().position(|a| a.contains('*')) {
                args.splice(i..=i, (1..=4).map(|k| format!("scene.part-{k}-of-4.png")));
            }
        }
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = rt_in(dir.path(), &refs);
        assert_eq!(o.status.code(), Some(0), "`{command}` (run as {args:?}) failed:\n{}{}", out(&o), err(&o));
        if let Some(name) = redirect {
            assert!(!o.stdout.is_empty(), "`{command}` printed nothing");
            std::fs::write(dir.join(name), &o.stdout).unwrap();
        }
    }
}

/// `rt ARGS` in `dir` refuses `value` of `flag` as a usage error (status 2) whose message begins
/// with clap's line for it: `expected`, then the value.
fn refuses_value(dir: &Path, args: &[&str], flag: &str, value: &str, expected: &str) {
    let o = rt_in(dir, args);
    assert_eq!(o.status.code(), Some(2), "{args:?}");
    let line = format!("error: invalid value '{value}' for '{flag}': {expected}, found `{value}`\n");
    assert!(err(&o).starts_with(&line), "{args:?}: {}", err(&o));
}

/// `rt bench --mesh 0` and `--threads 0` (and a render's `--threads 0`) are usage errors
/// (status 2) that say what is expected, not values silently changed to 1.
#[test]
fn zero_counts_are_refused() {
    let dir = TempDir::new("zero");
    dir.write("s.test", scene("8 6", "s.png"));
    for (args, flag) in [
        (&["bench", "--mesh", "0"][..], "--mesh <TRIANGLES>"),
        (&["bench", "--threads", "0", "s.test"][..], "--threads <THREADS>"),
        (&["--threads", "0", "s.test"][..], "--threads <THREADS>"),
    ] {
        let value = args[args.iter().position(|a| a.starts_with("--")).unwrap() + 1];
        refuses_value(dir.path(), args, flag, value, "expected a whole number of 1 or more");
    }
    assert!(!dir.join("s.png").exists(), "nothing rendered");
}

/// `rt bench --repeats` takes 1 to 1000 rounds: 0 is refused, and so is a count of billions,
/// which made the times' vector abort the process (status 134) before this check.
#[test]
fn bench_rounds_outside_1_to_1000_are_refused() {
    let dir = TempDir::new("repeats");
    dir.write("s.test", scene("8 6", "s.png"));
    for value in ["0", "1001", "4294967295", "x"] {
        let args = ["bench", "--repeats", value, "--mesh", "10"];
        refuses_value(
            dir.path(),
            &args,
            "--repeats <REPEATS>",
            value,
            "expected a whole number of rounds from 1 to 1000",
        );
    }
    // 1000 is taken: the run goes on to read the scene (none here).
    let o = rt_in(dir.path(), &["bench", "--repeats", "1000", "none.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(err(&o).starts_with("rt: cannot read scene file none.test: "), "{}", err(&o));
}

/// `--tile-size` takes 1 to 4096 pixels and is what `--stats-json` reports; the image is the
/// same at any size.
#[test]
fn tile_size_is_checked_reported_and_leaves_the_image_alone() {
    let dir = TempDir::new("tile-size");
    dir.write("s.test", scene("24 16", "s.png"));
    for bad in ["0", "4097", "8x8"] {
        let args = ["--tile-size", bad, "s.test"];
        refuses_value(
            dir.path(),
            &args,
            "--tile-size <PIXELS>",
            bad,
            "expected a whole number of pixels from 1 to 4096",
        );
    }
    assert!(!dir.join("s.png").exists(), "nothing rendered");
    let mut images = Vec::new();
    for (size, reported) in [(None, 32), (Some("5"), 5), (Some("48"), 48)] {
        let mut args = vec!["-q", "--stats-json", "-", "-o", "t.png", "s.test"];
        if let Some(size) = size {
            args.splice(0..0, ["--tile-size", size]);
        }
        let o = rt_in(dir.path(), &args);
        assert_eq!(o.status.code(), Some(0), "{size:?}: {}", err(&o));
        let v: serde_json::Value = serde_json::from_str(&out(&o)).expect("JSON");
        assert_eq!(v["settings"]["tile_size"], reported, "{size:?}");
        images.push(std::fs::read(dir.join("t.png")).unwrap());
    }
    assert!(images.windows(2).all(|w| w[0] == w[1]), "the image changed with the tile size");
}

/// The bench table says which rays it counts (the first bounce only) and, without --embree,
/// has no columns of ratios to Embree.
#[test]
fn bench_table_names_its_rays_and_drops_empty_columns() {
    let dir = TempDir::new("bench-table");
    dir.write("s.test", scene("16 12", "s.png"));
    let o = rt_in(dir.path(), &["bench", "--repeats", "1", "--threads", "1", "s.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let table = out(&o);
    assert!(table.contains(&format!("  {}\n", rt::bench::report::FIRST_BOUNCE)), "{table}");
    assert!(table.starts_with("s.test: 0 triangles, 1 sphere, 1 object (culling off); "), "{table}");
    let header = table.lines().find(|l| l.starts_with("kind")).expect("a header line");
    assert_eq!(
        header.split_whitespace().collect::<Vec<_>>(),
        ["kind", "rays", "engine", "best", "Mr/s", "median", "rounds", "vs", "scalar", "agreement"]
    );
    // Each row has as many columns: kind, rays, engine, best, median, rounds (the one asked
    // for), vs scalar, agreement.
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| ["primary ", "shadow ", "reflection "].iter().any(|k| l.starts_with(k)))
        .collect();
    // Five engines, and the AVX-512 kernels beside them where the CPU has AVX-512.
    let engines = 5 + rt::simd::Isa::Avx512.available() as usize;
    assert_eq!(rows.len(), 3 * engines, "{engines} engines, 3 ray kinds:\n{table}");
    for row in rows {
        assert_eq!(row.split_whitespace().count(), 8, "{row}");
        assert_eq!(row.split_whitespace().nth(5), Some("1"), "{row}");
        assert!(row.ends_with('%'), "{row}");
    }
}

/// `--scaling` times every engine on one thread too, in the same repeats: a "vs 1T" column and
/// JSON fields whose ratio is the speed-up; nothing of it without the flag or on one thread.
#[test]
fn bench_scaling_reports_the_speed_up_over_one_thread() {
    let dir = TempDir::new("bench-scaling");
    dir.write("s.test", scene("16 12", "s.png"));
    let json = |args: &[&str]| -> Vec<serde_json::Value> {
        let o = rt_in(dir.path(), args);
        assert_eq!(o.status.code(), Some(0), "{}", err(&o));
        out(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let lines = json(&["bench", "--json", "--repeats", "2", "--threads", "2", "--scaling", "s.test"]);
    assert!(!lines.is_empty());
    for l in &lines {
        let (n, one) = (l["mrays_per_s"].as_f64().unwrap(), l["one_thread_mrays_per_s"].as_f64().unwrap());
        assert!(n > 0.0 && one > 0.0, "{l}");
        assert!((l["scaling"].as_f64().unwrap() - n / one).abs() < 1e-12 * (n / one), "{l}");
        assert_eq!(l["threads"], 2, "{l}");
        assert_eq!(l["rounds"], 2, "{l}");
    }
    for args in [
        &["bench", "--json", "--repeats", "1", "--threads", "2", "s.test"][..],
        &["bench", "--json", "--repeats", "1", "--threads", "1", "--scaling", "s.test"],
    ] {
        for l in json(args) {
            assert!(l.get("scaling").is_none() && l.get("one_thread_mrays_per_s").is_none(), "{args:?}: {l}");
        }
    }
    let o = rt_in(dir.path(), &["bench", "--repeats", "1", "--threads", "2", "--scaling", "s.test"]);
    let table = out(&o);
    let header = table.lines().find(|l| l.starts_with("kind")).expect("a header line");
    assert!(header.contains(" vs 1T "), "{header}");
    let row = table.lines().find(|l| l.starts_with("primary ")).expect("a primary row");
    assert_eq!(row.split_whitespace().count(), 9, "{row}");
}

/// `rt bench --embree` in a build without Embree is a usage error (status 2) that says how to build.
#[cfg(not(feature = "embree"))]
#[test]
fn bench_embree_without_the_feature_is_refused() {
    let dir = TempDir::new("no-embree");
    dir.write("s.test", scene("8 6", "s.png"));
    let o = rt_in(dir.path(), &["bench", "--embree", "--repeats", "1", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(err(&o), "rt: --embree needs a build with `--features embree`\n");
    assert!(out(&o).is_empty());
}
