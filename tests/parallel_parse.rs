//! The parallel reader against the serial one: the same description (bit for bit), the same
//! image and the same list of errors (text, file:line, order), however the text is cut into
//! chunks, with errors on the lines around every cut.

mod common;

use proptest::prelude::*;
use rt::compile::{CompileOptions, compile};
use rt::scene::{Chunks, Limits, SceneDesc, SceneErrors, parse_chunked, parse_str_with};
use std::path::Path;

/// The description as text: `{:?}` prints every float so that it reads back to the same bits.
fn describe(result: &Result<SceneDesc, SceneErrors>) -> String {
    match result {
        Ok(desc) => format!("{desc:?}"),
        Err(SceneErrors::Parse(errors)) => errors.iter().map(|e| format!("{e}\n")).collect(),
        Err(e) => format!("other error: {e}"),
    }
}

fn read(text: &str, chunks: Chunks) -> String {
    read_within(text, chunks, &Limits::default())
}

fn read_within(text: &str, chunks: Chunks, limits: &Limits) -> String {
    describe(&parse_chunked(text, Path::new("cut.test"), limits, chunks))
}

/// Holds every cut of `text` into 1 to `max` chunks to the serial read.
fn assert_same_for_every_cut(text: &str, max: usize) {
    assert_same_for_every_cut_within(text, max, &Limits::default());
}

fn assert_same_for_every_cut_within(text: &str, max: usize, limits: &Limits) {
    let serial = read_within(text, Chunks::Serial, limits);
    for n in 1..=max {
        let parallel = read_within(text, Chunks::Parallel(n), limits);
        assert!(parallel == serial, "{n} chunks differ from the serial read:\n{parallel}\n---\n{serial}");
    }
}

/// Lines the fast path decodes, lines it must leave to the serial half, and bad lines of both.
const LINES: &[&str] = &[
    "vertex 0 0 0",
    "vertex 1 0 0",
    "vertex 0 1 0.5",
    "vertex -1.5e-3 +2 .5",
    "vertex 1. 2e1 -0",
    "vertexnormal 0 0 0 0 0 1",
    "vertexnormal 1 0 0 0 1 0",
    "tri 0 1 2",
    "tri 2 1 0",
    "tri +1 2 3",
    "tri 0 0 0",
    "trinormal 0 1 1",
    "  tri\t0 1 2  ",
    "tri 0 1 2\r",
    "tri 0 1\u{a0}2",
    "vertex 1\u{2003}2 3",
    "tri 0 1 -2",
    "tri 0 1 99999",
    "tri 0 1 4294967296",
    "tri 0 1 99999999999999999999",
    "tri 0 1 2.0",
    "tri 0 1",
    "tri 0 1 2 3",
    "trinormal 0 1 7",
    "vertex 1e40 0 0",
    "vertex nan 0 0",
    "vertex inf 0 0",
    "vertex 0x10 0 0",
    "vertex 1,5 0 0",
    "vertex 0 0",
    "vertex 0 0 0 0",
    "vertexnormal 0 0 0 0 0",
    "vertex\u{b}0 0 0",
    "vertex\u{c}0 0 0",
    "# a comment",
    "#camera 0 0 5 0 0 0 0 1 0 30",
    "# camera 0 0 5 0 0 0 0 1 0 30",
    "#camera 0 0 5 0 0 0 0 1 0",
    "#camera 0 0 0 0 0 0 0 1 0 30",
    "camera 0 0 3 0 0 0 0 1 0 50",
    "#tri 0 1 2",
    "   # indented comment",
    "",
    "   ",
    "translate 1 0 0",
    "rotate 0 0 1 30",
    "scale 2 2 2",
    "scale 0 1 1",
    "pushTransform",
    "popTransform",
    "popTransform",
    "ambient 0.1 0.2 0.3",
    "diffuse 1 0 0",
    "specular -1 0 0",
    "shininess 10",
    "sphere 0 0 0 1",
    "sphere 0 0 0 -1",
    "point 1 1 1 1 1 1",
    "directional 0 0 0 1 1 1",
    "attenuation 1 0 0",
    "maxverts 10",
    "trii 0 1 2",
    "Vertex 0 0 0",
    "größe 1 2",
];

const HEADER: &str = "size 32 24\ncamera 0 0 4 0 0 0 0 1 0 45\noutput o.png\n";

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Random scenes of good and bad lines, with `\n` or `\r\n` line ends.
    #[test]
    fn random_scenes_read_the_same_in_chunks(
        lines in proptest::collection::vec(proptest::sample::select(LINES), 0..60),
        crlf in any::<bool>(),
        header in any::<bool>(),
    ) {
        let end = if crlf { "\r\n" } else { "\n" };
        let mut text = if header { HEADER.replace('\n', end) } else { String::new() };
        for line in lines {
            text.push_str(line);
            text.push_str(end);
        }
        assert_same_for_every_cut(&text, 9);
    }

    /// The same under limits that the scenes cross: runs of decoded lines that would pass the
    /// most vertices or primitives are read a line at a time, each error on its line.
    #[test]
    fn limits_crossed_inside_a_run_of_decoded_lines_read_the_same_in_chunks(
        lines in proptest::collection::vec(proptest::sample::select(LINES), 0..60),
        max_vertices in 0u64..8,
        max_primitives in 0u64..6,
    ) {
        let mut text = HEADER.to_string();
        for line in lines {
            text.push_str(line);
            text.push('\n');
        }
        let limits = Limits { max_vertices, max_primitives, ..Limits::default() };
        assert_same_for_every_cut_within(&text, 9, &limits);
    }
}

/// Long runs of decoded lines that cross the vertex and primitive limits part-way, around a cut.
#[test]
fn a_limit_crossed_in_a_long_run_reports_each_line_after_it() {
    let mut text = HEADER.to_string();
    for i in 0..300 {
        text += &format!("vertex {i} 0 0\n");
        if i % 7 == 0 {
            text += "# a comment inside the run\n\n";
        }
    }
    for i in 0..300 {
        text += &format!("vertexnormal {i} 0 0 0 0 1\n");
    }
    for i in 0..200 {
        text += &format!("tri {i} {} {}\ntrinormal {i} 1 2\n", i + 1, i + 2);
    }
    let limits = Limits { max_vertices: 450, max_primitives: 250, ..Limits::default() };
    let serial = read_within(&text, Chunks::Serial, &limits);
    // 3 header lines, 300 vertices and 86 comment lines, then the 151st vertex normal.
    assert!(
        serial.contains("cut.test:540: vertexnormal: more than 450"),
        "the first normal past the limit: {serial}"
    );
    assert!(!serial.contains("cut.test:539:"), "the last normal within the limit: {serial}");
    for n in 1..=16 {
        assert_eq!(read_within(&text, Chunks::Parallel(n), &limits), serial, "{n} chunks");
    }
}

/// Errors right before and after each cut: with two chunks of a long file, the cut falls near
/// the middle, so bad lines are placed on every line around it.
#[test]
fn errors_near_the_cut_are_reported_once_and_in_order() {
    let mut lines: Vec<String> = HEADER.lines().map(str::to_string).collect();
    for i in 0..400 {
        lines.push(format!("vertex {i} 0 0"));
        lines.push(format!("tri {} {} {}", i, i / 2, i / 3));
    }
    let middle = lines.len() / 2;
    for (k, at) in (middle - 12..middle + 12).enumerate() {
        lines[at] = match k % 4 {
            0 => "tri 0 1 77777".to_string(),
            1 => "vertex 1 2".to_string(),
            2 => "bogus 1".to_string(),
            _ => "vertex 1 x 3".to_string(),
        };
    }
    let text = lines.join("\n");
    let serial = read(&text, Chunks::Serial);
    assert!(serial.lines().count() >= 24, "every bad line is reported: {serial}");
    assert!(serial.starts_with("cut.test:"), "{serial}");
    for n in 1..=16 {
        assert_eq!(read(&text, Chunks::Parallel(n)), serial, "{n} chunks");
    }
}

/// A scene over the size at which the default reader goes parallel: the description and the
/// rendered image are the same on 1 and on 4 threads.
#[test]
fn a_big_scene_renders_the_same_image_read_on_one_or_four_threads() {
    let mut text = String::from("size 48 36\ncamera 0 -3 1.2 0 0 0 0 0 1 45\npoint 4 -4 6 1 1 1\n");
    text.push_str("ambient .1 .1 .1\ndiffuse .6 .5 .4\nspecular .3 .3 .3\nshininess 30\n");
    let n = 160;
    for i in 0..=n {
        let theta = std::f32::consts::PI * i as f32 / n as f32;
        for j in 0..n {
            let phi = std::f32::consts::TAU * j as f32 / n as f32;
            let r = 1.0 + 0.05 * (7.0 * phi).sin();
            text += &format!(
                "vertex {} {} {}\n",
                r * theta.sin() * phi.cos(),
                r * theta.sin() * phi.sin(),
                r * theta.cos()
            );
        }
        if i % 40 == 20 {
            text += "pushTransform\nrotate 0 0 1 10\ndiffuse .2 .7 .3\n";
        }
    }
    for i in 0..n {
        for j in 0..n {
            let (a, b) = (i * n + j, i * n + (j + 1) % n);
            text += &format!("tri {a} {} {}\ntri {a} {} {b}\n", a + n, b + n, b + n);
        }
        if i % 50 == 25 {
            text += "popTransform\n";
        }
    }
    assert!(text.len() > 1 << 20, "big enough to be read in parallel: {} bytes", text.len());
    let path = Path::new("big.test");
    let one = parse_str_with(&text, path, &Limits::default(), 1).expect("good scene");
    let four = parse_str_with(&text, path, &Limits::default(), 4).expect("good scene");
    assert_eq!(format!("{one:?}"), format!("{four:?}"));
    assert_eq!(one.triangles.len(), 2 * n * n);
    let image = |desc: &SceneDesc| {
        common::render_rgb8(&compile(desc, &CompileOptions::default()), rt::trace::stream::Engine::Packet, 2)
    };
    let (a, b) = (image(&one), image(&four));
    assert!(a.iter().any(|&c| c > 0), "the mesh is in view");
    assert!(a == b, "the images differ");
}

/// Runs of lines long enough to be copied into the description on several threads (tens of
/// thousands of `vertex` and `tri` lines with nothing between them, then a material and more):
/// the same description, in the same order, as the serial read.
#[test]
fn long_runs_copied_on_threads_read_the_same() {
    let mut text = String::from("size 8 8\ncamera 0 0 5 0 0 0 0 1 0 45\n");
    let n = 300u32;
    for i in 0..n {
        for j in 0..n {
            text +=
                &format!("vertex {} {} {}\n", i as f32 * 0.01, j as f32 * 0.01, ((i * j) % 7) as f32 * 0.001);
        }
    }
    let tri = |text: &mut String, i: u32, j: u32| {
        let a = i * n + j;
        *text += &format!("tri {a} {} {}\ntri {} {} {}\n", a + 1, a + n, a + 1, a + n + 1, a + n);
    };
    for i in 0..n - 1 {
        if i == 200 {
            text += "diffuse .2 .7 .3\npushTransform\ntranslate 0 0 1\n";
        }
        for j in 0..n - 1 {
            tri(&mut text, i, j);
        }
    }
    text += "popTransform\n";
    let path = Path::new("runs.test");
    let serial = describe(&parse_chunked(&text, path, &Limits::default(), Chunks::Serial));
    for threads in [1, 2, 4] {
        let desc = parse_str_with(&text, path, &Limits::default(), threads).expect("good scene");
        assert_eq!(desc.triangles.len(), 2 * (n as usize - 1).pow(2));
        assert_eq!(format!("{desc:?}"), serial, "{threads} threads");
    }
}

/// A parse without digests (a render that writes no partial image) reads the same description;
/// every input file is still listed with its size, with an empty digest instead of 16 hex digits.
#[test]
fn digests_are_taken_only_when_asked_for() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/table.test");
    let bytes = std::fs::read(&path).unwrap();
    let limits = Limits::default();
    for threads in [1, 2] {
        let with = rt::scene::parse_bytes_digesting(&bytes, &path, &limits, threads, true).unwrap();
        let mut without = rt::scene::parse_bytes_digesting(&bytes, &path, &limits, threads, false).unwrap();
        assert!(with.inputs.len() >= 3, "the scene, its meshes and textures: {:?}", with.inputs);
        assert_eq!(with.inputs[0].bytes, bytes.len() as u64);
        for (w, o) in with.inputs.iter().zip(&without.inputs) {
            assert_eq!((&w.name, w.bytes), (&o.name, o.bytes));
            assert!(w.digest.len() == 16 && w.digest.bytes().all(|b| b.is_ascii_hexdigit()), "{w:?}");
            assert!(o.digest.is_empty(), "{o:?}");
        }
        without.inputs = with.inputs.clone();
        assert_eq!(format!("{with:?}"), format!("{without:?}"));
    }
}
