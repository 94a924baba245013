//! Never crash, never lose an image: random and mutated scenes, limits checked before allocating,
//! Ctrl-C, and the same bytes for every thread count.

mod common;
use common::TempDir;

use proptest::prelude::*;
use rt::compile::{BvhQuality, CompileOptions, compile};
use rt::render::{Part, RenderOptions, render};
use rt::scene::{Limits, SceneErrors, parse_str};
use rt::trace::stream::Engine;
use rt::util::rect::PixelRect;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod limited;

const RT: &str = env!("CARGO_BIN_EXE_rt");

/// Runs rt on (possibly hostile) input under the 2 GiB address-space limit and a time limit,
/// failing the test on a crash or a timeout (see `limited`).
fn rt(dir: &Path, args: &[&str]) -> Output {
    limited::rt_limited(dir, args, 120)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn conformance(name: &str) -> String {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/conformance/scenes").join(format!("{name}.test"));
    std::fs::read_to_string(path).unwrap()
}

const SCENES: [&str; 6] = ["scene1", "scene3", "scene4-specular", "scene5", "scene6", "scene7"];

/// Small limits, so that whatever the parser accepts compiles and renders quickly.
fn small_limits() -> Limits {
    Limits {
        max_pixels: 1 << 12,
        max_depth: 8,
        max_vertices: 1 << 12,
        max_area_samples: 16,
        max_primitives: 1 << 12,
        max_memory: 256 << 20,
    }
}

/// The fuzz target's body (fuzz/fuzz_targets/scene.rs): parse; if accepted, compile and render
/// an 8×8 corner. Must never panic. Beyond the fuzz target, the corner is rendered by the packet
/// engine and by the scalar oracle, and by the packet engine on the tree of another preset
/// (`fastest`), which must all give the same pixels bit for bit: an image is the same for every
/// engine and tree, however odd the scene that made it. (A scratch fuzzer that drew the preset
/// found rays along box faces that every engine missed in some trees; 256 cases rarely meet one,
/// and tests/robustness.rs holds that case itself.)
fn exercise(text: &str) {
    let Ok(desc) = parse_str(text, Path::new("fuzz/scene.test"), &small_limits()) else { return };
    let scene = compile(&desc, &CompileOptions::default());
    let part = Part::Rect(PixelRect { x0: 0, y0: 0, x1: scene.width.min(8), y1: scene.height.min(8) });
    let corner = |scene: &rt::compile::CompiledScene, engine| {
        let options = RenderOptions { threads: 1, engine, part: Some(part), ..RenderOptions::default() };
        render(scene, &options, None, None)
            .map(|r| r.pixels.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<_>>())
            .map_err(|e| e.to_string())
    };
    let scalar = corner(&scene, Engine::Scalar);
    let packet = corner(&scene, Engine::Packet);
    assert!(packet == scalar, "the packet engine's corner differs from the scalar oracle's:\n{text}");
    let fastest =
        compile(&desc, &CompileOptions { bvh_quality: BvhQuality::Fastest, ..CompileOptions::default() });
    let other_tree = corner(&fastest, Engine::Packet);
    assert!(other_tree == scalar, "the corner differs under --bvh fastest:\n{text}");
}

/// Words the format uses, numbers of every awkward kind, and junk.
const WORDS: &[&str] = &[
    "size",
    "maxdepth",
    "output",
    "camera",
    "sphere",
    "maxverts",
    "maxvertnorms",
    "vertex",
    "vertexnormal",
    "tri",
    "trinormal",
    "translate",
    "rotate",
    "scale",
    "pushTransform",
    "popTransform",
    "directional",
    "point",
    "attenuation",
    "ambient",
    "diffuse",
    "specular",
    "emission",
    "shininess",
    "area",
    "areasamples",
    "dielectric",
    "translucency",
    "model",
    "0",
    "1",
    "-1",
    "2",
    "3",
    "8",
    "0.5",
    "-0.5",
    "1e-30",
    "1e30",
    "3.4e38",
    "-3.4e38",
    "1e-45",
    "nan",
    "inf",
    "-0",
    "65536",
    "4294967296",
    "9223372036854775807",
    "99999999999999999999",
    "#",
    "\u{feff}",
    "x.png",
    "../x.png",
    "/tmp/x.png",
    "é",
    "\r",
    "0x10",
    "1.5.5",
];

fn token_scene() -> impl Strategy<Value = String> {
    let token = prop_oneof![
        8 => proptest::sample::select(WORDS).prop_map(str::to_string),
        1 => any::<u32>().prop_map(|n| n.to_string()),
        1 => any::<f32>().prop_map(|x| x.to_string()),
    ];
    let line = proptest::collection::vec(token, 0..12).prop_map(|t| t.join(" "));
    // Usually with a valid header, so that the rest gets past `size` and `camera`.
    (any::<bool>(), proptest::collection::vec(line, 0..40)).prop_map(|(header, lines)| {
        let mut text =
            if header { "size 9 7\ncamera 0 0 5 0 0 0 0 1 0 45\n".to_string() } else { String::new() };
        text += &lines.join("\n");
        text
    })
}

#[derive(Clone, Debug)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize, usize),
    ReplaceToken(usize, usize, String),
    InsertToken(usize, String),
    FlipByte(usize, u8),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    mutation_with(WORDS)
}

/// A [`Mutation`] whose new tokens come from `words`.
fn mutation_with(words: &'static [&'static str]) -> impl Strategy<Value = Mutation> {
    let word = proptest::sample::select(words).prop_map(str::to_string);
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::DuplicateLine(a, b)),
        (any::<usize>(), any::<usize>(), word.clone()).prop_map(|(l, t, w)| Mutation::ReplaceToken(l, t, w)),
        (any::<usize>(), word).prop_map(|(l, w)| Mutation::InsertToken(l, w)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::FlipByte(i, b)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn mutate(text: &str, mutations: &[Mutation]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for m in mutations {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match m {
            Mutation::DeleteLine(i) => {
                lines.remove(i % n);
            }
            Mutation::DuplicateLine(i, j) => {
                let l = lines[i % n].clone();
                lines.insert(j % (n + 1), l);
            }
            Mutation::ReplaceToken(i, t, w) => {
                let mut tokens: Vec<&str> = lines[i % n].split_whitespace().collect();
                if !tokens.is_empty() {
                    let k = t % tokens.len();
                    tokens[k] = w;
                    lines[i % n] = tokens.join(" ");
                }
            }
            Mutation::InsertToken(i, w) => lines[i % n] = format!("{} {w}", lines[i % n]),
            Mutation::FlipByte(i, b) => {
                let mut bytes = lines[i % n].clone().into_bytes();
                if !bytes.is_empty() {
                    let k = i / n % bytes.len();
                    bytes[k] ^= b;
                }
                lines[i % n] = String::from_utf8_lossy(&bytes).into_owned();
            }
            Mutation::Truncate(i) => lines.truncate(i % n + 1),
        }
    }
    lines.join("\n")
}

/// The conformance scenes shrunk to 9×7, so an accepted mutant renders fast.
fn small_scene(name: &str) -> String {
    conformance(name)
        .lines()
        .map(|l| if l.trim_start().starts_with("size") { "size 9 7" } else { l })
        .collect::<Vec<_>>()
        .join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_token_streams_never_panic(text in token_scene()) {
        exercise(&text);
    }

    #[test]
    fn mutated_real_scenes_never_panic(
        scene in proptest::sample::select(&SCENES[..]),
        mutations in proptest::collection::vec(mutation(), 1..8),
    ) {
        exercise(&mutate(&small_scene(scene), &mutations));
    }
}

/// Words of the OBJ format and indices and numbers that stress its reader.
const OBJ_WORDS: &[&str] = &[
    "v",
    "vt",
    "vn",
    "f",
    "o",
    "g",
    "s",
    "usemtl",
    "mtllib",
    "x.mtl",
    "0",
    "1",
    "2",
    "3",
    "-1",
    "-4",
    "99999999",
    "-99999999",
    "4294967296",
    "nan",
    "inf",
    "-inf",
    "1e39",
    "1e-45",
    "1/1",
    "1//1",
    "1/1/1",
    "-1/-1/-1",
    "0/0/0",
    "/",
    "//",
    "#",
    "\u{feff}",
    "l",
    "p",
    "\u{a0}",
    "\u{b}",
    "1\u{2003}2\u{2003}3\u{2003}4",
];

/// The small meshes and the textures of `scenes/assets`.
fn asset(name: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/assets").join(name)).unwrap()
}

/// Loads a mutated mesh, which must build no more triangles than the count that the memory
/// budget is checked against; one that loads is placed by `model` in a small scene and rendered.
fn exercise_mesh(text: &str) {
    let Ok(mesh) = rt::model::Mesh::parse(text.as_bytes(), Path::new("m.obj"), 1 << 12) else { return };
    let (triangles, _) = rt::model::count(text.as_bytes());
    assert!(
        mesh.triangles.len() as u64 <= triangles,
        "{} triangles built, {triangles} counted",
        mesh.triangles.len()
    );
    let dir = TempDir::new("mesh");
    std::fs::write(dir.path().join("m.obj"), text).unwrap();
    std::fs::write(dir.path().join("t.ppm"), b"P6 1 1 255 \x80\x80\x80").unwrap();
    let scene = "size 9 7\ncamera 0 2 6 0 0 0 0 1 0 45\npoint 2 4 4 1 1 1\nmaxdepth 2\n\
                 specular .3 .3 .3\nmodel t.ppm m.obj\n";
    std::fs::write(dir.path().join("s.test"), scene).unwrap();
    let desc = rt::scene::parse_file(&dir.path().join("s.test"), &small_limits()).expect("the mesh loaded");
    let scene = compile(&desc, &CompileOptions::default());
    let _ = render(&scene, &RenderOptions { threads: 1, ..RenderOptions::default() }, None, None);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutated_meshes_never_panic(
        mesh in proptest::sample::select(&["board.obj", "box.obj", "floor.obj"][..]),
        mutations in proptest::collection::vec(mutation_with(OBJ_WORDS), 1..8),
    ) {
        exercise_mesh(&mutate(&String::from_utf8(asset(mesh)).unwrap(), &mutations));
    }

    /// Bytes replaced (header bytes among them) and files cut short: the texture loads or is
    /// refused, never a panic.
    #[test]
    fn mutated_textures_never_panic(
        texture in proptest::sample::select(&["checker.png", "board.ppm"][..]),
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), any::<bool>()), 1..8),
        cut in proptest::option::of(any::<usize>()),
    ) {
        let mut bytes = asset(texture);
        for (at, byte, in_header) in edits {
            let at = if in_header { at % 64 } else { at } % bytes.len();
            bytes[at] = byte;
        }
        if let Some(cut) = cut {
            bytes.truncate(cut % bytes.len());
        }
        let _ = rt::texture::Texture::decode(&bytes, Path::new(texture), 1 << 28);
    }
}

/// The long randomized run that stands in for `cargo fuzz` where nightly is missing:
/// `RT_FUZZ_SECS=600 cargo test --release --test reliability -- --ignored --nocapture`.
#[test]
#[ignore]
fn randomized_run_for_a_while() {
    let seconds: u64 = std::env::var("RT_FUZZ_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(60);
    let start = Instant::now();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: u32::MAX,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let mut cases = 0u64;
    let strategy =
        (token_scene(), proptest::sample::select(&SCENES[..]), proptest::collection::vec(mutation(), 1..16));
    while start.elapsed() < Duration::from_secs(seconds) {
        let tree = strategy.new_tree(&mut runner).unwrap();
        let (tokens, scene, mutations) = proptest::strategy::ValueTree::current(&tree);
        exercise(&tokens);
        exercise(&mutate(&small_scene(scene), &mutations));
        cases += 2;
    }
    println!("{cases} random scenes in {:.0} s, no panic", start.elapsed().as_secs_f64());
}

// ---- findings of the fuzzer and the property tests, kept as regression tests ----

#[test]
fn regression_inputs() {
    for text in [
        // Huge but finite coordinates: world bounds overflow to infinity.
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nsphere 0 0 0 3.4e38\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nscale 1e19 1e19 1e19\nsphere 0 0 0 1e19\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nvertex 3e38 0 0\nvertex -3e38 0 0\nvertex 0 3e38 0\ntri 0 1 2\n",
        // Flat triangles 6e38 tall: every pair's box has area ∞·0 = NaN, which made obvhs's
        // PLOC pair a node with itself and index past its arrays (a fuzzed scene, which had
        // them infinitely tall: corners beyond f32 are an error since 8782bdf).
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nvertex 0 1 0\nvertex 1 1 0\nvertex 0 -1 0\nscale 1 3e37 1\nscale 1 10 1\n\
         tri 0 1 2\ntranslate 2 0 0\ntri 0 1 2\ntranslate 2 0 0\ntri 0 1 2\ntranslate 2 0 0\ntri 0 1 2\n\
         translate 2 0 0\ntri 0 1 2\ntranslate 2 0 0\ntri 0 1 2\n",
        // Tiny scales: degenerate (singular) transforms.
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nscale 1e-30 1e-30 1e-30\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nscale 1e-45 1 1\nsphere 0 0 0 1e-45\n",
        // Degenerate triangles, lights at the eye, zero-area everything.
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nvertex 0 0 0\ntri 0 0 0\npoint 0 0 5 1 1 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 1e-30\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 179.99999\nmaxdepth 8\nspecular 1 1 1\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 3.4e38 0 0 -3.4e38 0 1 0 45\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\narea 0 0 0 3.4e38\nareasamples 16\ndiffuse 1 1 1\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\ndielectric 1e30\ntranslucency 1\nmaxdepth 8\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nattenuation 1e-45 0 0\npoint 0 0 1 3e38 3e38 3e38\ndiffuse 3e38 3e38 3e38\nsphere 0 0 0 1\n",
        "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nrotate 1e-45 0 0 1e30\nsphere 0 0 0 1\n",
        "\u{feff}size 1 1\ncamera 0 0 1e-45 0 0 0 0 1 0 45\nsphere 0 0 0 1e-45\n",
    ] {
        exercise(text);
    }
}

// ---- limits: checked before allocating, with the memory it would have needed ----

fn parse_error(text: &str) -> String {
    match parse_str(text, Path::new("bad.test"), &Limits::default()) {
        Err(SceneErrors::Parse(e)) => e.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n"),
        other => panic!("expected errors, got {:?}", other.map(|_| ())),
    }
}

const HEADER: &str = "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\n";

#[test]
fn absurd_sizes_and_counts_say_how_much_memory() {
    let e = parse_error("size 1000000 1000000\ncamera 0 0 5 0 0 0 0 1 0 45\n");
    assert!(e.contains("would need 27000000000000 bytes (24.6 TiB) of memory (27 bytes per pixel)"), "{e}");
    // `maxverts` reserves nothing (docs/scene-format.md): its message names the vertex limit, not memory.
    let e = parse_error(&format!("{HEADER}maxverts 1000000000000\n"));
    assert!(e.contains("maxverts must be from 0 to ") && e.ends_with(", found 1000000000000"), "{e}");
    assert!(!e.contains("memory;") && !e.contains("would need"), "{e}");
    let e = parse_error(&format!("{HEADER}maxvertnorms 9223372036854775807\n"));
    assert!(e.contains("the limit follows --max-memory), found 9223372036854775807"), "{e}");
    let e = parse_error(&format!("{HEADER}maxdepth 100000\n"));
    assert!(e.contains("maxdepth must be from 1 to 64, found 100000"), "{e}");
    let e = parse_error(&format!("{HEADER}areasamples 100000000\n"));
    assert!(e.contains("areasamples must be from 1 to 65536, found 100000000"), "{e}");
    // Primitive counts: the limit stops the list before it grows past it.
    let limits = Limits { max_primitives: 3, ..Limits::default() };
    let text = format!("{HEADER}sphere 0 0 0 1\nsphere 0 0 0 1\nsphere 0 0 0 1\nsphere 0 0 0 1\n");
    let Err(SceneErrors::Parse(e)) = parse_str(&text, Path::new("bad.test"), &limits) else { panic!() };
    assert_eq!(e.len(), 1);
    let e = e[0].to_string();
    assert!(e.starts_with("bad.test:6: sphere: more than 3 triangles and spheres"), "{e}");
    assert!(e.contains("of memory"), "{e}");
}

#[test]
fn absurd_area_samples_on_the_command_line_are_refused() {
    let dir = TempDir::new("area");
    std::fs::write(dir.path().join("s.test"), format!("{HEADER}output out.png\n")).unwrap();
    let o = rt(dir.path(), &["--area-samples", "100000000", "s.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--area-samples"), "{}", stderr(&o));
    assert_eq!(dir.names(), ["s.test"]);
}

#[test]
fn too_many_area_samples_say_how_much_memory_and_many_shrink_the_tiles() {
    let dir = TempDir::new("samples");
    let mut scene = format!("{HEADER}diffuse 1 1 1\nsphere 0 0 0 1\noutput out.png\n");
    for i in 0..100 {
        scene += &format!("area {} 2 4 0.1\n", i as f32 * 0.01);
    }
    std::fs::write(dir.path().join("s.test"), &scene).unwrap();
    let o = rt(dir.path(), &["--area-samples", "65536", "s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(
            "6553600 shadow rays per shading point (100 lights, 65536 samples per area light; \
             --area-samples 65536; area lights at lines 6, 7, 8, 9, 10, 11, 12, 13, …)"
        ),
        "{e}"
    );
    assert!(e.contains("would need 400.0 MiB of memory per pixel; the limit is 256.0 MiB"), "{e}");
    assert_eq!(dir.names(), ["s.test"]);
    // Many samples that do fit: smaller tiles, the same pixels as with the default tiles.
    let text =
        format!("{HEADER}diffuse 1 1 1\nsphere 0 0 0 1\narea 0 2 4 0.5\narea 1 2 4 0.5\nareasamples 4\n");
    let scene = compile(
        &parse_str(&text, Path::new("a.test"), &Limits::default()).unwrap(),
        &CompileOptions::default(),
    );
    let big = render(&scene, &RenderOptions { threads: 2, ..RenderOptions::default() }, None, None).unwrap();
    let small = render(
        &scene,
        &RenderOptions { threads: 2, tile_size: Some(3), ..RenderOptions::default() },
        None,
        None,
    )
    .unwrap();
    assert!(rt::image_io::to_rgb8(&big.pixels) == rt::image_io::to_rgb8(&small.pixels));
}

// ---- the same image for every thread count and run ----

#[test]
fn same_bytes_for_every_thread_count_and_run() {
    let dir = TempDir::new("threads");
    let mut scene = conformance("scene6");
    scene = scene.replace("size 640 480", "size 161 97");
    scene += "\narea 1 1 3 0.5\nareasamples 4\n";
    std::fs::write(dir.path().join("s.test"), scene).unwrap();
    let mut images = Vec::new();
    for threads in ["1", "2", "3", "7", "1"] {
        let out = format!("t{threads}-{}.png", images.len());
        let o = rt(dir.path(), &["-q", "--threads", threads, "-o", &out, "s.test"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        images.push(std::fs::read(dir.path().join(out)).unwrap());
    }
    assert!(images.iter().all(|i| *i == images[0]), "images differ between thread counts or runs");
}

// ---- Ctrl-C and failures leave the old image and no temporary ----

/// A scene slow enough to be interrupted: many area-light samples on a large image.
fn slow_scene() -> String {
    "size 2000 2000\ncamera 0 0 5 0 0 0 0 1 0 45\nareasamples 4096\narea 2 2 4 1\narea -2 2 4 1\n\
     diffuse 0.8 0.8 0.8\nsphere 0 0 0 1.5\noutput out.png\n"
        .to_string()
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_promptly_and_keeps_the_old_image() {
    interrupt("INT", 130);
}

/// SIGTERM (what `timeout`, `kill` and Slurm send) and SIGHUP (a closed terminal) behave as
/// Ctrl-C: old image kept, no temporary left, status 128 + the signal's number.
#[cfg(unix)]
#[test]
fn sigterm_and_sighup_stop_like_ctrl_c() {
    interrupt("TERM", 143);
    interrupt("HUP", 129);
}

/// Sends SIGsignal to a render and checks what it leaves and its status.
fn interrupt(signal: &str, status: i32) {
    let dir = TempDir::new("signal");
    std::fs::write(dir.path().join("slow.test"), slow_scene()).unwrap();
    std::fs::write(dir.path().join("out.png"), b"old image").unwrap();
    // A signal that arrives before rt has installed its handler kills it outright (no exit
    // status): on a very busy machine, try again with a longer wait.
    for wait in [700, 2000, 5000] {
        let child = Command::new(RT)
            .args(["--threads", "2", "slow.test"])
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Let it get into the render (the handler is installed before the scene is read).
        std::thread::sleep(Duration::from_millis(wait));
        let sent = Instant::now();
        let kill =
            Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap();
        assert!(kill.success());
        let o = child.wait_with_output().unwrap();
        let took = sent.elapsed();
        assert_eq!(std::fs::read(dir.path().join("out.png")).unwrap(), b"old image");
        assert_eq!(dir.names(), ["out.png", "slow.test"], "no temporary left behind");
        if o.status.code().is_none() {
            continue;
        }
        assert_eq!(o.status.code(), Some(status), "SIG{signal}; stderr: {}", stderr(&o));
        assert!(stderr(&o).contains("render interrupted; out.png left untouched"), "{}", stderr(&o));
        assert!(took < Duration::from_secs(5), "stopped {took:?} after SIG{signal}");
        return;
    }
    panic!("rt never got to handle SIG{signal}");
}

#[test]
fn failed_write_leaves_the_old_image_and_no_temporary() {
    let dir = TempDir::new("failwrite");
    std::fs::write(dir.path().join("s.test"), format!("{HEADER}output sub/out.png\n")).unwrap();
    // The folder the image should go into does not exist: refused before the render (status 2,
    // as for other bad output names), nothing is left.
    let o = rt(dir.path(), &["s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).starts_with("rt: sub/out.png: cannot write into folder sub: "), "{}", stderr(&o));
    assert_eq!(dir.names(), ["s.test"]);
    // A folder where the image should be: refused before the render too; the folder remains.
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    std::fs::create_dir(dir.path().join("sub/out.png")).unwrap();
    let o = rt(dir.path(), &["s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let names: Vec<_> =
        std::fs::read_dir(dir.path().join("sub")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["out.png"]);
    assert!(dir.path().join("sub/out.png").is_dir());
}

#[test]
fn files_over_the_size_limit_are_refused_before_reading() {
    let dir = TempDir::new("huge");
    // Sparse: 2 GiB long, nothing on disk.
    let f = std::fs::File::create(dir.path().join("huge.test")).unwrap();
    f.set_len(2 << 30).unwrap();
    let o = rt(dir.path(), &["huge.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("is 2.0 GiB (2147483648 bytes); rt reads files of at most 1.0 GiB"),
        "{}",
        stderr(&o)
    );
    let obj = std::fs::File::create(dir.path().join("huge.obj")).unwrap();
    obj.set_len(2 << 30).unwrap();
    let e = rt::model::Mesh::load(&dir.path().join("huge.obj"), 100).unwrap_err();
    assert!(e.to_string().contains("rt reads files of at most 1.0 GiB"), "{e}");
}

/// A file of `SHARED_READ_BYTES` or more is read in slices on several threads: the bytes are the
/// file's for any count of threads and for lengths that do not divide evenly; a smaller file
/// and one thread take the plain read.
#[test]
fn big_files_read_in_slices_are_read_whole() {
    use rt::util::fs::{SHARED_READ_BYTES, read_regular_on};
    let dir = TempDir::new("slices");
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for len in [SHARED_READ_BYTES - 1, SHARED_READ_BYTES, SHARED_READ_BYTES + 65_537] {
        let bytes: Vec<u8> = (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        let path = dir.path().join(format!("f{len}.test"));
        std::fs::write(&path, &bytes).unwrap();
        for threads in [1, 2, 3] {
            let read = read_regular_on(&path, threads).unwrap();
            assert!(read == bytes, "{len} bytes on {threads} threads");
        }
    }
}

/// The progress bar appears on a terminal (a pseudo-terminal made by `script`) and not with
/// --quiet.
#[cfg(target_os = "linux")]
#[test]
fn progress_bar_on_a_terminal_only() {
    if Command::new("script").arg("--version").stdout(Stdio::null()).status().is_err() {
        eprintln!("`script` (util-linux) is missing; skipping");
        return;
    }
    let dir = TempDir::new("bar");
    let scene = conformance("scene6").replace("output scene6.png", "output out.png");
    std::fs::write(dir.path().join("s.test"), scene).unwrap();
    let run = |extra: &str| {
        let o = Command::new("script")
            .args(["-qec", &format!("{RT} --threads 2 {extra} s.test"), "/dev/null"])
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let shown = run("");
    assert!(shown.contains("tiles"), "a bar on a terminal: {shown:?}");
    let quiet = run("--quiet");
    assert!(!quiet.contains("tiles") && !quiet.contains("out.png"), "nothing with --quiet: {quiet:?}");
}

/// Regression (found by review of the fuzzer's depth cap): translucent mirrors split every path
/// in two at each bounce, so without a floor on the weight the ray tree of one pixel grew as
/// 2^maxdepth (this 4×4 scene traced 7 million rays at maxdepth 64). `shade::scatter` now drops
/// secondary rays below `MIN_SPLIT_THROUGHPUT`.
#[test]
fn translucent_mirrors_do_not_branch_without_bound() {
    let text = "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nmaxdepth 64\nspecular 0.9 0.9 0.9\n\
                translucency 0.5\ndielectric 1.5\nsphere 0 0 0 1\nsphere 0 0 2.5 0.5\n\
                sphere 0 0 -2.5 0.5\npoint 1 1 3 1 1 1\n";
    let scene = compile(
        &parse_str(text, Path::new("deep.test"), &Limits::default()).unwrap(),
        &CompileOptions::default(),
    );
    let r = render(&scene, &RenderOptions { threads: 1, ..RenderOptions::default() }, None, None).unwrap();
    assert!(r.counts.total() < 100_000, "{} rays for 16 pixels", r.counts.total());
}

// ---- round two (issue 13): standard streams, signals, temporaries ----

/// A closed pipe or a full device on stdout or stderr is an exit status (74), never a panic
/// (101), and the image is written all the same.
#[cfg(target_os = "linux")]
#[test]
fn closed_or_full_standard_streams_are_a_status_not_a_panic() {
    let dir = TempDir::new("streams");
    std::fs::write(dir.path().join("s.test"), format!("{HEADER}sphere 0 0 0 1\noutput out.png\n")).unwrap();
    let full = || Stdio::from(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap());
    let run = |stdout: Stdio, stderr: Stdio, args: &[&str]| {
        let mut c = Command::new(RT);
        c.args(args).current_dir(dir.path()).stdin(Stdio::null()).stdout(stdout).stderr(stderr);
        c
    };
    // Full stdout: the summary cannot be written; the image is.
    let o = run(full(), Stdio::piped(), &["s.test"]).output().unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("rt: cannot write to standard output: No space left on device"),
        "{}",
        stderr(&o)
    );
    assert!(dir.path().join("out.png").is_file());
    // A closed pipe (`rt s.test | true`): the reader is gone before rt writes.
    let mut child = run(Stdio::piped(), Stdio::piped(), &["s.test"]).spawn().unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(74), "{}", stderr(&o));
    assert!(stderr(&o).contains("Broken pipe"), "{}", stderr(&o));
    // Full stderr with a bad scene: still status 2; --help into a full stdout: 74.
    std::fs::write(dir.path().join("bad.test"), "size 1 1\nbogus\n").unwrap();
    let o = run(Stdio::null(), full(), &["bad.test"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    for args in [&["--help"][..], &["diff", "--help"], &["--version"]] {
        let o = run(full(), Stdio::piped(), args).output().unwrap();
        assert_eq!(o.status.code(), Some(74), "{args:?}: {}", stderr(&o));
    }
}

// ---- round two (issue 13): the ray budget ----

/// Three nested translucent dielectric mirrors with a specular colour of 4: each split gives its
/// two rays 2.5 times the parent's weight, so the old floor (weights halve at each split) never
/// stopped the tree, which grew ~1.8x per level (7.6 GB after 30 s at maxdepth 64).
const AMPLIFYING: &str = "size 16 16\ncamera 0 0 5 0 0 0 0 1 0 45\nmaxdepth 64\ntranslucency 0.5\n\
                          dielectric 1.5\nspecular 4 4 4\nsphere 0 0 0 1\nsphere 0 0 0 0.6\n\
                          sphere 0 0 0 0.3\noutput out.png\n";

#[test]
fn coefficients_above_one_keep_the_ray_tree_bounded() {
    let scene = compile(
        &parse_str(AMPLIFYING, Path::new("amp.test"), &Limits::default()).unwrap(),
        &CompileOptions::default(),
    );
    assert_eq!(scene.split_gain, 2.5);
    let r = render(&scene, &RenderOptions { threads: 1, ..RenderOptions::default() }, None, None).unwrap();
    // The floor's bound: at most 3072 rays per pixel at each depth.
    let per_pixel = r.counts.reflection / 256;
    assert!(per_pixel <= 63 * rt::shade::MAX_LEVEL_WIDTH, "{per_pixel} secondary rays per pixel");
    assert_eq!(r.counts.capped, 0);
    // From the command line, under 2 GiB of address space: it renders.
    let dir = TempDir::new("amplify");
    std::fs::write(dir.path().join("amp.test"), AMPLIFYING).unwrap();
    let o = limited::rt_limited(dir.path(), &["--threads", "2", "amp.test"], 60);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("out.png").is_file());
}

/// With a gain of at most 1 the floor is the old one: the scene of the first round's regression
/// traces exactly the rays it traced then.
#[test]
fn the_floor_is_unchanged_for_coefficients_up_to_one() {
    let text = "size 4 4\ncamera 0 0 5 0 0 0 0 1 0 45\nmaxdepth 64\nspecular 0.9 0.9 0.9\n\
                translucency 0.5\ndielectric 1.5\nsphere 0 0 0 1\nsphere 0 0 2.5 0.5\n\
                sphere 0 0 -2.5 0.5\npoint 1 1 3 1 1 1\n";
    let scene = compile(
        &parse_str(text, Path::new("d.test"), &Limits::default()).unwrap(),
        &CompileOptions::default(),
    );
    assert_eq!(scene.split_gain, 1.0);
    assert_eq!(rt::shade::split_floor(1.0, 40), rt::shade::MIN_SPLIT_THROUGHPUT);
}

/// A tiny image whose every pixel needs more than the cap: 65536 area-light samples make each
/// secondary ray cost 65537 rays. The capped pixels are the same for every thread count and tile
/// size, and the command line names the lines that cause it.
#[test]
fn pixels_over_the_ray_cap_stop_their_trees_and_name_the_lines() {
    let text = "size 2 2\ncamera 0 0 5 0 0 0 0 1 0 10\nmaxdepth 64\nareasamples 65536\narea 1 1 3 0.2\n\
                specular 0.9 0.9 0.9\ndiffuse 0.5 0.5 0.5\ntranslucency 0.5\ndielectric 1.5\n\
                sphere 0 0 0 1\nsphere 0 0 2.5 0.5\nsphere 0 0 -2.5 0.5\noutput out.png\n";
    let scene = compile(
        &parse_str(text, Path::new("c.test"), &Limits::default()).unwrap(),
        &CompileOptions::default(),
    );
    let a = render(&scene, &RenderOptions { threads: 2, ..RenderOptions::default() }, None, None).unwrap();
    let b = render(
        &scene,
        &RenderOptions { threads: 1, tile_size: Some(1), ..RenderOptions::default() },
        None,
        None,
    )
    .unwrap();
    assert_eq!(a.counts, b.counts);
    assert_eq!(a.counts.capped, 4);
    // Each secondary ray costs 65537 of the 1048576: at most 15 per pixel.
    assert!(a.counts.reflection <= 4 * 15, "{:?}", a.counts);
    assert!(rt::image_io::to_rgb8(&a.pixels) == rt::image_io::to_rgb8(&b.pixels));
    let dir = TempDir::new("cap");
    std::fs::write(dir.path().join("c.test"), text).unwrap();
    let o = limited::rt_limited(dir.path(), &["c.test"], 60);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "rt: warning: 4 pixels reached the cap of 1048576 rays per pixel (maxdepth 64 at line 3, \
             translucent surfaces from line 10, mirrors from line 10, areasamples 65536 at line 4; \
             area light at line 5); their deepest rays were not traced"
        ),
        "{}",
        stderr(&o)
    );
}

/// One shading point whose shadow rays alone pass the cap is refused before the render.
#[test]
fn a_shading_point_over_the_ray_cap_is_refused_before_the_render() {
    let dir = TempDir::new("capstatic");
    let mut text = format!("{HEADER}diffuse 1 1 1\nsphere 0 0 0 1\noutput out.png\nareasamples 65536\n");
    for i in 0..16 {
        text += &format!("area {i} 2 4 0.1\n");
    }
    std::fs::write(dir.path().join("s.test"), &text).unwrap();
    limited::refused(
        dir.path(),
        &["s.test"],
        30,
        "s.test: 1048576 shadow rays per shading point (16 lights, 65536 samples per area light; \
         areasamples 65536 at line 6; area lights at lines 7, 8, 9, 10, 11, 12, 13, 14, …) are \
         over the cap of 1048576 rays per pixel",
    );
    assert_eq!(dir.names(), ["s.test"]);
}

// ---- round two (issue 13): the memory budget, applied before allocation ----

/// 2M junk lines (20 MB): the error list keeps the first 100 and counts the rest, so the run
/// stays small and quick (it took 456 MB before the cap).
#[test]
fn the_error_list_is_capped_with_a_count_of_the_rest() {
    let dir = TempDir::new("junk");
    let mut text = String::from(HEADER);
    text += &"junk line\n".repeat(2_000_000);
    std::fs::write(dir.path().join("junk.test"), text).unwrap();
    let e = limited::refused(
        dir.path(),
        &["--max-memory", "1G", "junk.test"],
        60,
        "junk.test: and 1999900 more errors (rt lists the first 100)",
    );
    assert_eq!(e.lines().count(), 102, "100 errors, the count, the summary");
    assert!(e.ends_with("rt: 2000000 errors in junk.test; no image written\n"), "{e}");
}

/// An OBJ face line of 10^7 corners costs 2 bytes a triangle in the file; its triangles are
/// counted before tobj builds anything, and refused under a small budget with what they need.
#[test]
fn obj_faces_are_counted_before_anything_is_built() {
    let dir = TempDir::new("faces");
    let mut obj = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nf");
    obj += &" 1 2 3".repeat(3_333_334);
    obj.push('\n');
    std::fs::write(dir.path().join("big.obj"), obj).unwrap();
    std::fs::write(dir.path().join("t.ppm"), b"P6\n1 1\n255\n\xff\xff\xff").unwrap();
    std::fs::write(dir.path().join("m.test"), format!("{HEADER}model t.ppm big.obj\n")).unwrap();
    let e = limited::refused(dir.path(), &["--max-memory", "256M", "m.test"], 60, "m.test:3: model: model");
    assert!(
        e.contains("big.obj has 10000000 triangles and 3 vertices: loading it would need 1.2 GiB; the memory budget leaves"),
        "{e}"
    );
}

/// A grey PNG of 8000² pixels is 62 KB on disk and 64 MB decoded; its decoded size is checked
/// from the header against the budget before decoding, and a texture keeps 3 bytes a texel
/// (it took 1.5 GB as `Vec3` texels).
#[test]
fn texture_sizes_are_checked_before_decoding_and_texels_are_8_bit() {
    let dir = TempDir::new("texture");
    let file = std::fs::File::create(dir.path().join("grey.png")).unwrap();
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), 8000, 8000);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().unwrap();
    writer.write_image_data(&vec![128u8; 8000 * 8000]).unwrap();
    writer.finish().unwrap();
    std::fs::write(
        dir.path().join("quad.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("m.test"), format!("{HEADER}model grey.png quad.obj\noutput m.png\n"))
        .unwrap();
    let e = limited::refused(dir.path(), &["--max-memory", "128M", "m.test"], 60, "texture");
    assert!(
        e.contains("grey.png is 8000x8000 pixels: decoding it would need 61.0 MiB and keeping it 183.1 MiB, 244.1 MiB in all; the memory budget leaves"),
        "{e}"
    );
    // What the run holds at its peak, over the same scene with a 1×1 texture: the decode and
    // the texels the budget counts, 61.0 + 183.1 MiB, give or take a tenth. The compiled scene
    // shares the description's texels: it copied them until a hostile-input probe found a grey
    // 8000² PNG peaking at 1.7 times the budget it had been admitted under.
    let peak = |texture: &str| {
        std::fs::write(
            dir.path().join("p.test"),
            format!("{HEADER}model {texture} quad.obj\noutput p.png\n"),
        )
        .unwrap();
        let o = limited::rt_limited(dir.path(), &["--stats-json", "-", "p.test"], 60);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let json = String::from_utf8(o.stdout).unwrap();
        let at =
            json.find("\"peak_rss_compile\":").expect("the compile's peak") + "\"peak_rss_compile\":".len();
        json[at..].split([',', '}']).next().unwrap().parse::<f64>().unwrap()
    };
    std::fs::write(dir.path().join("one.ppm"), b"P6\n1 1\n255\n\x80\x80\x80").unwrap();
    let held = peak("grey.png") - peak("one.ppm");
    let budgeted = (8000.0 * 8000.0) * (1.0 + 3.0);
    assert!(held < 1.1 * budgeted, "the texture held {:.1} MiB at the peak", held / f64::from(1 << 20));
    let o = limited::rt_limited(dir.path(), &["-q", "m.test"], 60);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t = rt::texture::Texture::load(&dir.path().join("grey.png"), 1 << 30).unwrap();
    assert_eq!(t.bytes(), 3 * 8000 * 8000);
    assert_eq!(t.sample(glam::Vec2::new(0.3, 0.6)), glam::Vec3::splat(128.0 / 255.0));
}

/// Primitive counts, `rt bench --mesh` and the image size follow `--max-memory`; every refusal
/// says what would be needed.
#[test]
fn counts_and_bench_meshes_follow_the_memory_budget() {
    let dir = TempDir::new("budget");
    let mut text = format!("{HEADER}output s.png\n");
    text += &"sphere 0 0 0 1\n".repeat(5000);
    std::fs::write(dir.path().join("s.test"), &text).unwrap();
    limited::refused(
        dir.path(),
        &["--max-memory", "1M", "s.test"],
        30,
        "s.test:1642: sphere: 0 triangles, 1639 spheres and 1 transform would take 1.0 MiB from the file to the render (256, 640 and 384 bytes each, the first transform free); the memory budget is 1.0 MiB (see --max-memory)",
    );
    let mut tris = format!("{HEADER}output t.png\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n");
    tris += &"tri 0 1 2\n".repeat(5000);
    std::fs::write(dir.path().join("t.test"), &tris).unwrap();
    limited::refused(
        dir.path(),
        &["--max-memory", "1M", "t.test"],
        30,
        "t.test:4103: tri: more than 4096 triangles and spheres (up to 256 bytes each from the file to the render: 1.0 MiB of memory; the limit follows --max-memory)",
    );
    let o = limited::rt_limited(dir.path(), &["-q", "--max-memory", "64M", "s.test"], 30);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    limited::refused(
        dir.path(),
        &["--max-memory", "1K", "s.test"],
        30,
        "s.test:1: size: image of 8x6 pixels would need 1296 bytes (1.3 KiB) of memory (27 bytes per pixel); the limit is 37 pixels",
    );
    limited::refused(
        dir.path(),
        &["bench", "--mesh", "1000000000000"],
        30,
        "--mesh 1000000000000: the scene text and its render would need 465.7 TiB; the memory budget is",
    );
    limited::refused(dir.path(), &["--max-memory", "lots", "s.test"], 30, "`lots` is not a size");
}

/// `--threads 100000` is clamped to 256 threads (it panicked in `thread::scope`); a thread that
/// cannot be started is an error (status 1) that says so, not a panic.
#[test]
fn threads_are_clamped_and_a_failed_spawn_is_an_error() {
    let dir = TempDir::new("threads");
    std::fs::write(
        dir.path().join("s.test"),
        format!("{HEADER}sphere 0 0 0 1\noutput s.png\n").replace("size 8 6", "size 512 512"),
    )
    .unwrap();
    let o = limited::rt_limited(dir.path(), &["-q", "--threads", "100000", "s.test"], 60);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // 256 workers fit in far less address space: their stacks (2 MiB each), the one malloc
    // arena and the rest. Nested compile pools and glibc's 8 arenas per core (64 MiB each) took
    // 1.5 GiB on 2 cores (and 2 GiB at times, failing the run above).
    let cores = rt::util::pool::cores() as u64;
    let o = limited::rt_within(
        dir.path(),
        &["-q", "--threads", "256", "s.test"],
        60,
        (1 << 30) + (128 << 20) * cores,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // As a user that may run one process (thread) only, no worker can be started.
    if rustix::process::geteuid().as_raw() != 0 {
        eprintln!("not root: cannot take another user's process limit; skipping the spawn failure");
        return;
    }
    // And a scene of over 1 MiB, which is read in slices on several threads: a helper that
    // cannot be started leaves its slices to the reading thread, the scanner's chunks likewise.
    let big =
        std::fs::read_to_string(dir.path().join("s.test")).unwrap() + &"# padding line\n".repeat(80_000);
    std::fs::write(dir.path().join("big.test"), big).unwrap();
    for scene in ["s.test", "big.test"] {
        let mut command = Command::new(RT);
        command.args(["-q", "-o", "/dev/null.png", "--threads", "2", scene]).current_dir(dir.path());
        limited::limit_processes(&mut command, 1);
        let o = limited::output_within(command, 60);
        assert_eq!(o.status.code(), Some(1), "{scene}: {}", stderr(&o));
        assert!(stderr(&o).contains("rt: cannot start 2 render threads"), "{scene}: {}", stderr(&o));
    }
    // The bench's workers wait for each other at the clock's start line: when the second cannot
    // be started (a limit of two: this thread and the first worker), the first must not wait
    // for it forever.
    for processes in [1, 2] {
        let mut command = Command::new(RT);
        command.args(["bench", "--threads", "2", "--repeats", "1", "s.test"]).current_dir(dir.path());
        limited::limit_processes(&mut command, processes);
        let o = limited::output_within(command, 60);
        assert_eq!(o.status.code(), Some(1), "limit {processes}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("rt: cannot start a benchmark thread"),
            "limit {processes}: {}",
            stderr(&o)
        );
    }
}

// ---- round two (issue 13): messages ----

/// A 10 MB token is echoed as 64 characters and a count; escape sequences in a scene reach the
/// terminal escaped (an OSC title and a clear-screen were passed through raw).
#[test]
fn echoed_text_is_cut_and_escaped() {
    let dir = TempDir::new("echo");
    let token = "x".repeat(10 << 20);
    std::fs::write(
        dir.path().join("t.test"),
        format!("{HEADER}sphere 0 0 0 {token}\n\x1b]0;owned\x07 1 2\n"),
    )
    .unwrap();
    let e = limited::refused(
        dir.path(),
        &["t.test"],
        30,
        &format!("parameter 4 (radius) `{}… (10485696 more bytes)` is not a number", "x".repeat(64)),
    );
    assert!(e.len() < 1000, "{} bytes of stderr", e.len());
    assert!(!e.contains('\x1b') && !e.contains('\x07'), "{e:?}");
    assert!(e.contains("t.test:4: \\x1b]0;owned\\x07: unknown command"), "{e}");
}

/// UTF-16 and Latin-1 scenes get one error with a hint, not "unknown command" with NUL bytes.
#[test]
fn other_encodings_are_named_with_a_hint() {
    let dir = TempDir::new("encoding");
    let utf16: Vec<u8> =
        [0xff, 0xfe].into_iter().chain(HEADER.encode_utf16().flat_map(|u| u.to_le_bytes())).collect();
    std::fs::write(dir.path().join("u.test"), utf16).unwrap();
    limited::refused(
        dir.path(),
        &["u.test"],
        20,
        "u.test: is UTF-16 (little-endian byte order mark FF FE), not UTF-8 text; rt reads scene files as UTF-8: convert it, e.g. with `iconv -f UTF-16 -t UTF-8",
    );
    let mut latin1 = format!("{HEADER}# caf").into_bytes();
    latin1.extend_from_slice(b"\xe9 ok in a comment\nsph\xe8re 0 0 0 1\n");
    std::fs::write(dir.path().join("l.test"), latin1).unwrap();
    let e = limited::refused(
        dir.path(),
        &["l.test"],
        20,
        "l.test:4: sph\u{fffd}re: byte 0xE8 at column 4 is not UTF-8",
    );
    assert_eq!(e.lines().count(), 2, "{e}");
}

/// Derived camera and light values are checked as the renderer computes them, in single
/// precision: they rendered an all-black image with status 0.
#[test]
fn derived_camera_and_light_values_are_finite() {
    let dir = TempDir::new("derived");
    let cases = [
        (
            "size 8 6\ncamera 3e38 0 0 -3e38 0 0 0 1 0 45\n",
            "t.test:2: camera: eye minus center (300000000000000000000000000000000000000 0 0 minus -300000000000000000000000000000000000000 0 0) overflows single precision",
        ),
        (
            "size 8 6\ncamera 0 0 5 0 0 0 0 1e-45 0 45\n",
            "t.test:2: camera: up (0 0.000000000000000000000000000000000000000000001 0) is too short to give a direction in single precision",
        ),
        (
            "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nscale 1e30 1 1\ndirectional 1e30 0 0 1 1 1\n",
            "t.test:4: directional: light direction 1000000000000000000000000000000 0 0 is not finite under the current transform (inf 0 0)",
        ),
        (
            "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nscale 1e30 1 1\npoint 1e30 0 0 1 1 1\n",
            "t.test:4: point: light position 1000000000000000000000000000000 0 0 is not finite",
        ),
    ];
    for (text, expected) in cases {
        std::fs::write(dir.path().join("t.test"), text).unwrap();
        limited::refused(dir.path(), &["t.test"], 20, expected);
    }
}
