//! The scene reader on bad and good input: every error names the file, the line, the command and
//! what was expected; one parse reports every error it finds; good input is read as the format says.

mod common;

use common::TempDir;
use glam::{DMat4 as Mat4, DVec3, Vec3};
use rt::scene::{
    DEFAULT_MAX_DEPTH, LightDesc, Limits, Material, SceneDesc, SceneErrors, parse_file, parse_str,
};
use std::path::Path;

/// A valid header: the lines `bad` and `good` put before the line under test (which is line 3).
const HEADER: &str = "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\n";

fn parse(text: &str) -> Result<SceneDesc, SceneErrors> {
    parse_str(text, Path::new("bad.test"), &Limits::default())
}

/// Every error of a text that must not parse, as (line, message).
fn errors(text: &str) -> Vec<(u32, String)> {
    match parse(text) {
        Ok(_) => panic!("parsed without error:\n{text}"),
        Err(SceneErrors::Parse(errors)) => errors.iter().map(|e| (e.span.line, e.to_string())).collect(),
        Err(e) => panic!("not a parse error: {e}"),
    }
}

/// The one error of `HEADER` + `lines`; asserts there is exactly one and it is on `line`.
fn error_at(lines: &str, line: u32) -> String {
    let text = format!("{HEADER}{lines}\n");
    let all = errors(&text);
    assert_eq!(all.len(), 1, "expected one error, got {all:#?}");
    assert_eq!(all[0].0, line, "line of {:?}", all[0].1);
    all[0].1.clone()
}

/// The one error of `HEADER` + `line`, which is line 3.
fn bad(line: &str) -> String {
    error_at(line, 3)
}

fn good(body: &str) -> SceneDesc {
    let text = format!("{HEADER}{body}\n");
    parse(&text).unwrap_or_else(|e| panic!("{e}\nin:\n{text}"))
}

// ---- commands and parameter counts ----

#[test]
fn unknown_command() {
    assert_eq!(bad("frobnicate 1 2"), "bad.test:3: frobnicate: unknown command");
}

#[test]
fn unknown_command_suggests_a_near_one() {
    assert_eq!(bad("sphre 0 0 0 1"), "bad.test:3: sphre: unknown command (did you mean `sphere`?)");
    assert_eq!(
        bad("pushtransform"),
        "bad.test:3: pushtransform: unknown command (did you mean `pushTransform`?)"
    );
    // Commands are case-sensitive: `Sphere` is not `sphere`.
    assert_eq!(bad("Sphere 0 0 0 1"), "bad.test:3: Sphere: unknown command (did you mean `sphere`?)");
}

#[test]
fn too_few_parameters() {
    assert_eq!(bad("sphere 0 0 1"), "bad.test:3: sphere: expected 4 parameters (x y z radius), found 3");
    assert_eq!(
        bad("camera 0 0 5 0 0 0 0 1 0"),
        "bad.test:3: camera: expected 10 parameters \
         (eyex eyey eyez centerx centery centerz upx upy upz fovy), found 9"
    );
    assert_eq!(bad("output"), "bad.test:3: output: expected 1 parameter (file name), found 0");
    assert_eq!(bad("tri 0 1"), "bad.test:3: tri: expected 3 parameters (v1 v2 v3), found 2");
}

#[test]
fn too_many_parameters() {
    assert_eq!(bad("sphere 0 0 0 1 5"), "bad.test:3: sphere: expected 4 parameters (x y z radius), found 5");
    assert_eq!(bad("output my image.png"), "bad.test:3: output: expected 1 parameter (file name), found 2");
    assert_eq!(bad("maxdepth 3 4"), "bad.test:3: maxdepth: expected 1 parameter (depth), found 2");
    assert_eq!(
        error_at("pushTransform 1\npopTransform", 3),
        "bad.test:3: pushTransform: expected no parameters, found 1"
    );
}

/// rt has no end-of-line comments (docs/scene-format.md): a `# note` after a command is an error
/// at its line, and the message says that a comment takes a line of its own.
#[test]
fn a_comment_after_a_command_is_an_error_with_a_hint() {
    let hint = "; a `#` comment takes a line of its own (`#` starts a comment only as a line's first word)";
    assert_eq!(
        bad("sphere 0 0 0 1 # ball"),
        format!("bad.test:3: sphere: expected 4 parameters (x y z radius), found 6{hint}")
    );
    assert_eq!(
        bad("diffuse 1 0 0 # red"),
        format!("bad.test:3: diffuse: expected 3 parameters (r g b), found 5{hint}")
    );
    // Lines the parallel scanner decodes (vertex, tri) take the same path.
    assert_eq!(
        error_at("vertex 0 0 0 # origin", 3),
        format!("bad.test:3: vertex: expected 3 parameters (x y z), found 5{hint}")
    );
    assert_eq!(
        error_at("vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\ntri 0 1 2 #front", 6),
        format!("bad.test:6: tri: expected 3 parameters (v1 v2 v3), found 4{hint}")
    );
    // A value that is itself a comment, and the `area` light's own count message.
    assert_eq!(
        bad("maxdepth #3"),
        format!("bad.test:3: maxdepth: parameter 1 (depth) `#3` is not an integer{hint}")
    );
    assert_eq!(
        bad("area 0 0 4 1 # lamp"),
        format!(
            "bad.test:3: area: expected 4 parameters (x y z radius) or 7 (x y z radius r g b), found 6{hint}"
        )
    );
    // No hint for an unknown command, nor for a line without a `#` word; `#` inside a word is a word.
    assert_eq!(bad("frobnicate 1 # x"), "bad.test:3: frobnicate: unknown command");
    assert_eq!(bad("sphere 0 0 0 1 5"), "bad.test:3: sphere: expected 4 parameters (x y z radius), found 5");
    assert_eq!(good("output a#1.png").output, Some(("a#1.png".to_string(), 3)));
}

// ---- numbers ----

#[test]
fn parameter_that_is_not_a_number() {
    assert_eq!(bad("sphere 0 0 0 x"), "bad.test:3: sphere: parameter 4 (radius) `x` is not a number");
    assert_eq!(bad("translate 1.2.3 0 0"), "bad.test:3: translate: parameter 1 (x) `1.2.3` is not a number");
    assert_eq!(bad("diffuse 1 0,5 0"), "bad.test:3: diffuse: parameter 2 (g) `0,5` is not a number");
}

#[test]
fn nan_and_infinity_are_rejected() {
    assert_eq!(bad("sphere nan 0 0 1"), "bad.test:3: sphere: parameter 1 (x) `nan` is not a finite number");
    assert_eq!(bad("sphere 0 NaN 0 1"), "bad.test:3: sphere: parameter 2 (y) `NaN` is not a finite number");
    assert_eq!(bad("sphere 0 0 inf 1"), "bad.test:3: sphere: parameter 3 (z) `inf` is not a finite number");
    assert_eq!(
        bad("translate -infinity 0 0"),
        "bad.test:3: translate: parameter 1 (x) `-infinity` is not a finite number"
    );
}

#[test]
fn number_too_large_for_f32() {
    assert_eq!(
        bad("sphere 0 0 0 1e40"),
        "bad.test:3: sphere: parameter 4 (radius) `1e40` is too large (at most about 3.4e38)"
    );
    assert_eq!(
        bad("translate -1e39 0 0"),
        "bad.test:3: translate: parameter 1 (x) `-1e39` is too large (at most about 3.4e38)"
    );
}

#[test]
fn non_integer_where_an_integer_is_expected() {
    assert_eq!(bad("size 640.5 480"), "bad.test:3: size: parameter 1 (width) `640.5` is not an integer");
    assert_eq!(bad("maxdepth 2.0"), "bad.test:3: maxdepth: parameter 1 (depth) `2.0` is not an integer");
    assert_eq!(
        error_at("vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\ntri 0 1 x", 6),
        "bad.test:6: tri: parameter 3 (v3) `x` is not an integer"
    );
}

#[test]
fn integer_too_large_for_i64() {
    assert_eq!(
        bad("size 99999999999999999999 480"),
        "bad.test:3: size: parameter 1 (width) `99999999999999999999` is too large \
         (at most 9223372036854775807)"
    );
}

// ---- indices ----

const TRIANGLE: &str = "vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n";

#[test]
fn vertex_index_not_defined_yet() {
    assert_eq!(
        error_at(&format!("{TRIANGLE}tri 0 1 5"), 6),
        "bad.test:6: tri: vertex index 5 is not defined yet (3 so far, numbered 0 to 2)"
    );
    // Exactly the count is one too many.
    assert_eq!(
        error_at(&format!("{TRIANGLE}tri 3 1 2"), 6),
        "bad.test:6: tri: vertex index 3 is not defined yet (3 so far, numbered 0 to 2)"
    );
    assert_eq!(
        error_at("vertex 0 0 0\ntri 0 0 1", 4),
        "bad.test:4: tri: vertex index 1 is not defined yet (1 so far, numbered 0)"
    );
    assert_eq!(bad("tri 0 1 2"), "bad.test:3: tri: vertex index 0 is not defined yet (none so far)");
}

#[test]
fn vertex_defined_after_use_does_not_count() {
    assert_eq!(
        error_at("vertex 0 0 0\nvertex 1 0 0\ntri 0 1 2\nvertex 0 1 0", 5),
        "bad.test:5: tri: vertex index 2 is not defined yet (2 so far, numbered 0 to 1)"
    );
}

#[test]
fn negative_vertex_index() {
    assert_eq!(
        error_at(&format!("{TRIANGLE}tri 0 -1 2"), 6),
        "bad.test:6: tri: vertex index -1 is negative (indices count from 0)"
    );
}

#[test]
fn trinormal_indexes_the_vertexnormal_list() {
    // Three plain vertices do not make trinormal 0 1 2 valid.
    assert_eq!(
        error_at(&format!("{TRIANGLE}trinormal 0 1 2"), 6),
        "bad.test:6: trinormal: vertexnormal index 0 is not defined yet (none so far); \
         trinormal indexes the vertexnormal list, not the vertex list"
    );
    let normals = "vertexnormal 0 0 0 0 0 1\nvertexnormal 1 0 0 0 0 1\n";
    assert_eq!(
        error_at(&format!("{normals}trinormal 0 1 7"), 5),
        "bad.test:5: trinormal: vertexnormal index 7 is not defined yet (2 so far, numbered 0 to 1)"
    );
    assert_eq!(
        error_at(&format!("{normals}trinormal -3 0 1"), 5),
        "bad.test:5: trinormal: vertexnormal index -3 is negative (indices count from 0)"
    );
}

// ---- the matrix stack ----

#[test]
fn pop_with_only_the_base_matrix() {
    assert_eq!(
        bad("popTransform"),
        "bad.test:3: popTransform: no pushTransform to match (only the base matrix is left)"
    );
    assert_eq!(
        error_at("pushTransform\npopTransform\npopTransform", 5),
        "bad.test:5: popTransform: no pushTransform to match (only the base matrix is left)"
    );
}

#[test]
fn push_with_stray_parameters_still_pushes() {
    // The bad push is reported once; its pop does not also fail.
    assert_eq!(
        error_at("pushTransform now\nscale 2 2 2\npopTransform", 3),
        "bad.test:3: pushTransform: expected no parameters, found 1"
    );
}

// ---- size ----

#[test]
fn zero_and_negative_size() {
    assert_eq!(bad("size 0 480"), "bad.test:3: size: width and height must be positive, found 0 480");
    assert_eq!(bad("size -640 480"), "bad.test:3: size: width and height must be positive, found -640 480");
    assert_eq!(bad("size 640 -1"), "bad.test:3: size: width and height must be positive, found 640 -1");
}

#[test]
fn size_too_large_to_allocate_states_the_memory() {
    // 10^10 pixels at 27 bytes each (the tiles' f32 results, the f32 image, the 8-bit image).
    assert_eq!(
        bad("size 100000 100000"),
        "bad.test:3: size: image of 100000x100000 pixels would need 270000000000 bytes \
         (251.5 GiB) of memory (27 bytes per pixel); the limit is 268435456 pixels (6.8 GiB)"
    );
    // 2^64 pixels: the byte count is exact, not saturated at u64::MAX.
    assert_eq!(
        bad("size 4294967296 4294967296"),
        "bad.test:3: size: image of 4294967296x4294967296 pixels would need \
         498062089990157893632 bytes (432.0 EiB) of memory (27 bytes per pixel); the limit is \
         268435456 pixels (6.8 GiB)"
    );
    // 2^126 pixels: past u128 at 27 bytes each, said as an estimate, not u128::MAX.
    assert_eq!(
        bad("size 9223372036854775807 9223372036854775807"),
        "bad.test:3: size: image of 9223372036854775807x9223372036854775807 pixels would need \
         about 2.3e39 bytes of memory (27 bytes per pixel); the limit is 268435456 pixels (6.8 GiB)"
    );
}

#[test]
fn size_limit_is_inclusive_and_configurable() {
    let limits = Limits { max_pixels: 48, ..Limits::default() };
    // 8x6 is exactly 48 pixels.
    assert!(parse_str(HEADER, Path::new("bad.test"), &limits).is_ok());
    let text = "size 7 7\ncamera 0 0 5 0 0 0 0 1 0 45\n";
    let Err(SceneErrors::Parse(e)) = parse_str(text, Path::new("bad.test"), &limits) else {
        panic!("7x7 is over a 48-pixel limit");
    };
    assert_eq!(
        e[0].to_string(),
        "bad.test:1: size: image of 7x7 pixels would need 1323 bytes (1.3 KiB) of memory \
         (27 bytes per pixel); the limit is 48 pixels (1.3 KiB)"
    );
}

// ---- camera ----

#[test]
fn camera_eye_equals_center() {
    assert_eq!(
        bad("camera 1 2 3 1 2 3 0 1 0 45"),
        "bad.test:3: camera: eye and center are the same point (1 2 3)"
    );
}

#[test]
fn camera_up_parallel_to_view() {
    assert_eq!(
        bad("camera 0 0 5 0 0 0 0 0 1 45"),
        "bad.test:3: camera: up (0 0 1) is parallel to the view direction from eye to center (0 0 -5)"
    );
    assert_eq!(
        bad("camera 0 0 5 0 0 0 0 0 -2 45"),
        "bad.test:3: camera: up (0 0 -2) is parallel to the view direction from eye to center (0 0 -5)"
    );
    assert_eq!(bad("camera 0 0 5 0 0 0 0 0 0 45"), "bad.test:3: camera: up must not be zero");
}

#[test]
fn camera_fovy_out_of_range() {
    for fovy in ["0", "180", "200", "-45", "0.0"] {
        assert_eq!(
            bad(&format!("camera 0 0 5 0 0 0 0 1 0 {fovy}")),
            format!("bad.test:3: camera: fovy must be more than 0 and less than 180 degrees, found {fovy}")
        );
    }
    // A fovy under 180 that reads as 180 in f32 says so (it said "found 180").
    assert_eq!(
        bad("camera 0 0 5 0 0 0 0 1 0 179.999999999"),
        "bad.test:3: camera: fovy must be more than 0 and less than 180 degrees, found 179.999999999 (180 in f32)"
    );
}

#[test]
fn camera_far_away_is_fine() {
    // Large but finite coordinates must not overflow the checks into a false "parallel".
    let scene = good("camera 0 0 1e18 0 0 0 0 1 0 45");
    assert_eq!(scene.camera.eye, Vec3::new(0.0, 0.0, 1e18));
    // Farther, the single-precision frame of the renderer would be zero (a black image): refused.
    let e = errors("size 8 6\ncamera 0 0 1e30 0 0 0 0 1 0 45\n");
    assert!(e[0].1.contains("are too close to give a view direction in single precision"), "{e:?}");
}

// ---- missing commands (errors about the whole file) ----

#[test]
fn missing_size() {
    assert_eq!(
        errors("camera 0 0 5 0 0 0 0 1 0 45\nsphere 0 0 0 1\n"),
        [(0, "bad.test: no `size w h` command".to_string())]
    );
}

#[test]
fn missing_camera() {
    assert_eq!(
        errors("size 8 6\nsphere 0 0 0 1\n"),
        [(0, "bad.test: no `camera eye center up fovy` command".to_string())]
    );
}

#[test]
fn empty_file_misses_both() {
    assert_eq!(
        errors(""),
        [
            (0, "bad.test: no `size w h` command".to_string()),
            (0, "bad.test: no `camera eye center up fovy` command".to_string()),
        ]
    );
}

#[test]
fn bad_size_or_camera_line_is_not_also_missing() {
    assert_eq!(
        errors("size 0 6\ncamera 0 0 5 0 0 0 0 1 0 0\n"),
        [
            (1, "bad.test:1: size: width and height must be positive, found 0 6".to_string()),
            (
                2,
                "bad.test:2: camera: fovy must be more than 0 and less than 180 degrees, found 0".to_string()
            ),
        ]
    );
}

// ---- values out of their domain ----

#[test]
fn zero_rotation_axis() {
    assert_eq!(bad("rotate 0 0 0 45"), "bad.test:3: rotate: rotation axis must not be zero, found 0 0 0");
}

#[test]
fn long_rotation_axis_is_normalised() {
    // |axis|² overflows f32; the axis is still a good axis.
    let scene = good("rotate 0 0 1e30 90\nsphere 0 0 0 1");
    let m = scene.transforms[scene.spheres[0].transform as usize];
    let x = m.transform_vector3(DVec3::X);
    assert!((x - DVec3::Y).length() < 1e-6, "rotated x axis {x}");
}

#[test]
fn zero_scale() {
    assert_eq!(bad("scale 1 0 1"), "bad.test:3: scale: scale factors must be non-zero, found 1 0 1");
}

#[test]
fn negative_and_zero_radius() {
    assert_eq!(bad("sphere 0 0 0 -1"), "bad.test:3: sphere: radius must be positive, found -1");
    assert_eq!(bad("sphere 0 0 0 0"), "bad.test:3: sphere: radius must be positive, found 0");
}

#[test]
fn primitives_beyond_the_range_of_f32_under_their_transform_are_errors_on_their_lines() {
    // Found by a hostile-input probe: the f32 engines saw none of these (the triangle's corners
    // were ±∞, the ellipsoid's kernel squared 1e40), the f64 reference engine rendered them.
    let text = format!(
        "{HEADER}vertex -1 -1 0\nvertex 1 -1 0\nvertex 0 1 0\nfrob\npushTransform\nscale 1e20 1e20 1e20\n\
         scale 1e20 1e20 1e20\ntri 0 1 2\ntrinormal\nsphere 0 0 0 1\npopTransform\nscale 1 1 1e-30\n\
         sphere 0 0 0 1\ntri 0 1 2\n"
    );
    let all: Vec<String> = errors(&text).into_iter().map(|(_, m)| m).collect();
    assert_eq!(
        all,
        [
            "bad.test:6: frob: unknown command",
            "bad.test:10: tri: corner 1 (vertex 0: -1 -1 0) is not finite under the current transform \
             (-inf -inf 0)",
            "bad.test:11: trinormal: expected 3 parameters (v1 v2 v3), found 0",
            "bad.test:12: sphere: it reaches beyond the range of f32 (about ±3.4e38) under the current \
             transform (centre 0 0 0)",
            "bad.test:15: sphere: the current transform flattens it too far to trace in f32 (its axes \
             in a ratio of 1.0e30, at most 3e22)",
        ]
    );
    // Within the range: the same lines under 1e18 twice, an ellipsoid of ratio 1e20.
    good(
        "vertex -1 -1 0\nvertex 1 -1 0\nvertex 0 1 0\npushTransform\nscale 1e18 1e18 1e18\n\
         scale 1e18 1e18 1e18\ntri 0 1 2\nsphere 0 0 0 1\npopTransform\nscale 1 1 1e-20\nsphere 0 0 0 1",
    );
}

#[test]
fn a_radius_that_reads_as_zero_in_single_precision_says_so() {
    assert_eq!(
        bad("sphere 0 0 0 1e-46"),
        "bad.test:3: sphere: radius must be positive, found 1e-46 (a number too small to hold: it reads as 0)"
    );
    assert_eq!(
        bad("sphere 0 0 0 1e-400"),
        "bad.test:3: sphere: radius must be positive, found 1e-400 (a number too small to hold: it reads as 0)"
    );
    assert_eq!(
        bad("scale 1e-400 1 1"),
        "bad.test:3: scale: scale factors must be non-zero, found 1e-400 1 1 (a number too small to hold: it \
         reads as 0)"
    );
    assert_eq!(
        bad("tri 0 1 -9223372036854775809"),
        "bad.test:3: tri: parameter 3 (v3) `-9223372036854775809` is too small (at least -9223372036854775808)"
    );
    assert_eq!(
        bad("attenuation 1e-50 0 0"),
        "bad.test:3: attenuation: attenuation must be non-negative and not all zero, found 1e-50 0 0 \
         (a number too small to hold: it reads as 0)"
    );
    // Parameters are echoed as written.
    assert_eq!(bad("sphere 0 0 0 -0.0"), "bad.test:3: sphere: radius must be positive, found -0.0");
}

#[test]
fn lines_ended_by_a_lone_carriage_return_are_named_first() {
    // Classic Mac OS line breaks: the whole file is one line to a reader of LF and CR LF.
    let text = "size 8 6\rcamera 0 0 5 0 0 0 0 1 0 45\rsphere 0 0 0 1\r";
    let all = errors(text);
    let messages: Vec<&str> = all.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(
        messages,
        [
            "bad.test: line 1 holds a carriage return (CR) that is not followed by a line feed: lines \
             must end in LF or CR LF (a file whose lines end in CR alone reads as one line)",
            "bad.test:1: size: expected 2 parameters (width height), found 18",
            "bad.test: no `camera eye center up fovy` command",
        ]
    );
    // The note names the first line (counted in line feeds) that holds one.
    let all = errors(&format!("{HEADER}frob\nsphere 0 0\r0 1\rx\n"));
    assert_eq!(
        all[0].1,
        "bad.test: line 4 holds a carriage return (CR) that is not followed by a line feed: \
         lines must end in LF or CR LF (a file whose lines end in CR alone reads as one line)"
    );
    assert_eq!(all.len(), 3, "{all:#?}");
    // A file that parses is not searched: CR stays whitespace there.
    assert_eq!(good("sphere 0 0\r0 1").spheres.len(), 1);
}

#[test]
fn attenuation_all_zero_or_negative() {
    assert_eq!(
        bad("attenuation 0 0 0"),
        "bad.test:3: attenuation: attenuation must be non-negative and not all zero, found 0 0 0"
    );
    assert_eq!(
        bad("attenuation 1 -0.5 0"),
        "bad.test:3: attenuation: attenuation must be non-negative and not all zero, found 1 -0.5 0"
    );
}

#[test]
fn maxdepth_out_of_range() {
    assert_eq!(bad("maxdepth 0"), "bad.test:3: maxdepth: maxdepth must be from 1 to 64, found 0");
    assert_eq!(bad("maxdepth 65"), "bad.test:3: maxdepth: maxdepth must be from 1 to 64, found 65");
    assert_eq!(good("maxdepth 64").max_depth, 64);
}

#[test]
fn negative_colour_and_shininess() {
    assert_eq!(
        bad("diffuse 0.5 -1 0"),
        "bad.test:3: diffuse: colour components must be non-negative, found 0.5 -1 0"
    );
    assert_eq!(
        bad("point 0 0 0 1 1 -1"),
        "bad.test:3: point: colour components must be non-negative, found 1 1 -1"
    );
    assert_eq!(bad("shininess -2"), "bad.test:3: shininess: shininess must be non-negative, found -2");
}

#[test]
fn zero_light_direction() {
    assert_eq!(
        bad("directional 0 0 0 1 1 1"),
        "bad.test:3: directional: light direction must not be zero, found 0 0 0"
    );
}

// ---- every error in one run ----

#[test]
fn every_error_is_reported_in_line_order() {
    let text = "# a scene with four bad lines\r\n\
                \r\n\
                size 8 6\r\n\
                sphere 0 0 0 x\r\n\
                \t# an indented comment\r\n\
                camera 0 0 5 0 0 0 0 1 0 45\r\n\
                \r\n\
                vertex 0 0 0\r\n\
                frob\r\n\
                tri 0 0 9\r\n\
                   \r\n\
                popTransform\r\n";
    assert_eq!(
        errors(text),
        [
            (4, "bad.test:4: sphere: parameter 4 (radius) `x` is not a number".to_string()),
            (9, "bad.test:9: frob: unknown command".to_string()),
            (10, "bad.test:10: tri: vertex index 9 is not defined yet (1 so far, numbered 0)".to_string()),
            (
                12,
                "bad.test:12: popTransform: no pushTransform to match (only the base matrix is left)"
                    .to_string()
            ),
        ]
    );
}

#[test]
fn errors_display_one_per_line_with_file_level_errors_last() {
    let Err(e) = parse("sphere 0 0 0 -1\nfrob\n") else {
        panic!("parsed");
    };
    assert_eq!(
        e.to_string(),
        "bad.test:1: sphere: radius must be positive, found -1\n\
         bad.test:2: frob: unknown command\n\
         bad.test: no `size w h` command\n\
         bad.test: no `camera eye center up fovy` command"
    );
}

#[test]
fn a_bad_vertex_still_takes_its_number() {
    // Only the vertex line is wrong; `tri 0 1 2` refers to three vertex lines and is not reported.
    assert_eq!(
        error_at("vertex 0 0 0\nvertex 1 0 zero\nvertex 0 1 0\ntri 0 1 2", 4),
        "bad.test:4: vertex: parameter 3 (z) `zero` is not a number"
    );
    assert_eq!(
        error_at(
            "vertexnormal 0 0 0 0 0 1\nvertexnormal 1 0 0\nvertexnormal 0 1 0 0 0 1\ntrinormal 0 1 2",
            4
        ),
        "bad.test:4: vertexnormal: expected 6 parameters (x y z nx ny nz), found 3"
    );
}

#[test]
fn vertex_count_limit() {
    let limits = Limits { max_vertices: 2, ..Limits::default() };
    let text = format!("{HEADER}vertex 0 0 0\nvertexnormal 0 0 0 0 0 1\nvertex 1 1 1\n");
    let Err(SceneErrors::Parse(e)) = parse_str(&text, Path::new("bad.test"), &limits) else {
        panic!("over the vertex limit");
    };
    assert_eq!(e.len(), 1);
    assert_eq!(e[0].to_string(), "bad.test:5: vertex: more than 2 vertices and vertex normals");
    let limit = "the most vertex and vertexnormal lines a scene may have (the limit follows --max-memory)";
    assert_eq!(
        bad("maxverts -1"),
        format!("bad.test:3: maxverts: maxverts must be from 0 to 268435456, {limit}, found -1")
    );
    // Over the limit: the same message, which speaks of no memory (maxverts reserves none).
    assert_eq!(
        bad("maxvertnorms 268435457"),
        format!(
            "bad.test:3: maxvertnorms: maxvertnorms must be from 0 to 268435456, {limit}, found 268435457"
        )
    );
    let limits = Limits { max_vertices: 2, ..Limits::default() };
    let Err(SceneErrors::Parse(e)) =
        parse_str(&format!("{HEADER}maxverts 3\n"), Path::new("bad.test"), &limits)
    else {
        panic!("maxverts over the limit");
    };
    assert_eq!(
        e[0].to_string(),
        format!("bad.test:3: maxverts: maxverts must be from 0 to 2, {limit}, found 3")
    );
}

// ---- files that cannot be read ----

#[test]
fn missing_file_names_the_path() {
    let scratch = TempDir::new("missing");
    let path = scratch.join("no-such-scene.test");
    let err = parse_file(&path, &Limits::default()).expect_err("file does not exist");
    let SceneErrors::Io { path: p, source } = &err else {
        panic!("not an I/O error: {err}");
    };
    assert_eq!(p, &path);
    assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
    assert_eq!(err.to_string(), format!("cannot read scene file {}: {source}", path.display()));
}

#[test]
fn directory_names_the_path() {
    let scratch = TempDir::new("directory");
    let dir = scratch.path();
    let err = parse_file(dir, &Limits::default()).expect_err("a directory is not a scene");
    let SceneErrors::Io { path: p, source } = &err else {
        panic!("not an I/O error: {err}");
    };
    assert_eq!(p, dir);
    assert_eq!(source.kind(), std::io::ErrorKind::IsADirectory);
    assert!(err.to_string().starts_with(&format!("cannot read scene file {}: ", dir.display())), "{err}");
}

#[test]
fn parse_file_reports_the_file_name_in_errors() {
    let scratch = TempDir::new("named");
    let path = scratch.join("broken.test");
    std::fs::write(&path, "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nbogus\n").unwrap();
    let err = parse_file(&path, &Limits::default()).expect_err("bogus line");
    assert_eq!(err.to_string(), format!("{}:3: bogus: unknown command", path.display()));
}

// ---- good input ----

#[test]
fn number_forms() {
    let scene = good("sphere .7 +1 -.8 640\nsphere 1e2 -2E-1 7. 1");
    let s = &scene.spheres;
    assert_eq!(s[0].center, Vec3::new(0.7, 1.0, -0.8));
    assert_eq!(s[0].radius, 640.0);
    assert_eq!(s[1].center, Vec3::new(100.0, -0.2, 7.0));
    let scene = good("size +16 0012");
    assert_eq!((scene.width, scene.height), (16, 12));
}

#[test]
fn white_space_line_endings_and_comments() {
    let text = "# comment first\r\n\
                \r\n\
                \tsize\t8   6   \r\n\
                \t  # indented comment\r\n\
                #camera 9 9 9 0 0 0 0 1 0 45\r\n\
                camera 0 0 5  0 0 0\t0 1 0 45 \t\r\n\
                sphere 0 0 0 1\t\r\n\
                \t\r\n\
                sphere 0 0 0 2";
    let scene = parse(text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((scene.width, scene.height), (8, 6));
    assert_eq!(scene.camera.eye, Vec3::new(0.0, 0.0, 5.0));
    assert_eq!(scene.spheres.len(), 2);
    assert_eq!(scene.spheres[0].line, 7);
    assert_eq!(scene.spheres[1].line, 9, "last line without a line ending");
}

#[test]
fn byte_order_mark_is_ignored() {
    let scene = parse("\u{feff}size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\n").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((scene.width, scene.height), (8, 6));
}

#[test]
fn camera_fields() {
    let scene = good("camera -4 -4 4 1 0 0 0 1 0 30");
    let c = scene.camera;
    assert_eq!(c.eye, Vec3::new(-4.0, -4.0, 4.0));
    assert_eq!(c.center, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(c.up, Vec3::new(0.0, 1.0, 0.0));
    assert_eq!(c.fovy_deg, 30.0);
    assert_eq!(scene.path, Path::new("bad.test"));
}

#[test]
fn defaults() {
    let scene = good("sphere 0 0 0 1\npoint 1 2 3 1 1 1");
    assert_eq!(scene.max_depth, DEFAULT_MAX_DEPTH);
    assert_eq!(DEFAULT_MAX_DEPTH, 5);
    assert_eq!(scene.output, None);
    let m = scene.materials[scene.spheres[0].material as usize];
    assert_eq!(m, Material::default());
    assert_eq!(m.ambient, Vec3::splat(0.2));
    assert_eq!(m.diffuse, Vec3::ZERO);
    assert_eq!(m.specular, Vec3::ZERO);
    assert_eq!(m.emission, Vec3::ZERO);
    assert_eq!(m.shininess, 0.0);
    assert_eq!(
        scene.lights,
        [LightDesc::Point {
            position: DVec3::new(1.0, 2.0, 3.0),
            color: Vec3::ONE,
            attenuation: Vec3::new(1.0, 0.0, 0.0),
        }]
    );
    assert_eq!(scene.transforms[scene.spheres[0].transform as usize], Mat4::IDENTITY);
}

#[test]
fn output_and_maxdepth() {
    let scene = good("maxdepth 2\noutput pic.ppm");
    assert_eq!(scene.max_depth, 2);
    assert_eq!(scene.output, Some(("pic.ppm".to_string(), 4)));
}

#[test]
fn attenuation_applies_to_later_point_lights() {
    let scene =
        good("point 0 0 0 1 1 1\nattenuation 0 0 1\npoint 1 0 0 1 1 1\ndirectional 0 1 0 0.5 0.5 0.5");
    let att: Vec<Vec3> = scene
        .lights
        .iter()
        .filter_map(|l| match l {
            LightDesc::Point { attenuation, .. } => Some(*attenuation),
            LightDesc::Directional { .. } => None,
        })
        .collect();
    assert_eq!(att, [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0)]);
    assert_eq!(scene.lights[2], LightDesc::Directional { direction: Vec3::Y, color: Vec3::splat(0.5) });
}

#[test]
fn transforms_right_multiply_in_opengl_order() {
    let scene = good(&format!("translate 1 2 3\nscale 2 2 2\n{TRIANGLE}tri 0 1 2"));
    let t = Mat4::from_translation(DVec3::new(1.0, 2.0, 3.0));
    let s = Mat4::from_scale(DVec3::splat(2.0));
    let tri = scene.triangles[0];
    let m = scene.transforms[tri.transform as usize];
    assert_eq!(m, t * s);
    // Scale first, then translate: (1, 0, 0) goes to (3, 2, 3), not (4, 4, 6).
    assert_eq!(m.transform_point3(DVec3::X), DVec3::new(3.0, 2.0, 3.0));
    // Geometry stays in object space.
    assert_eq!(scene.triangle_vertices(&tri), [Vec3::ZERO, Vec3::X, Vec3::Y]);
    assert_eq!(tri.line, 8);
}

#[test]
fn push_and_pop_restore_the_matrix() {
    let scene = good(
        "translate 1 0 0\npushTransform\nscale 2 2 2\nsphere 0 0 0 1\npopTransform\nsphere 0 0 0 1\n\
         pushTransform\npushTransform\nrotate 0 1 0 90\npopTransform\npopTransform\nsphere 0 0 0 1",
    );
    let t = Mat4::from_translation(DVec3::X);
    let m = |i: usize| scene.transforms[scene.spheres[i].transform as usize];
    assert_eq!(m(0), t * Mat4::from_scale(DVec3::splat(2.0)));
    assert_eq!(m(1), t);
    assert_eq!(m(2), t);
    assert_eq!(scene.transforms[0], Mat4::IDENTITY);
}

#[test]
fn each_primitive_keeps_the_material_current_at_its_declaration() {
    let scene = good(&format!(
        "diffuse 1 0 0\nsphere 0 0 0 1\n{TRIANGLE}diffuse 0 1 0\nshininess 20\ntri 0 1 2\n\
         ambient 0 0 0\nemission 0.1 0.2 0.3\nspecular 1 1 1\nsphere 1 1 1 1"
    ));
    let sphere = |i: usize| scene.materials[scene.spheres[i].material as usize];
    let tri = scene.materials[scene.triangles[0].material as usize];
    assert_eq!(sphere(0).diffuse, Vec3::X);
    assert_eq!(sphere(0).ambient, Vec3::splat(0.2));
    assert_eq!(sphere(0).shininess, 0.0);
    assert_eq!(tri.diffuse, Vec3::Y);
    assert_eq!(tri.shininess, 20.0);
    assert_eq!(tri.ambient, Vec3::splat(0.2));
    assert_eq!(
        sphere(1),
        Material {
            ambient: Vec3::ZERO,
            diffuse: Vec3::Y,
            specular: Vec3::ONE,
            emission: Vec3::new(0.1, 0.2, 0.3),
            shininess: 20.0,
        }
    );
}

#[test]
fn trinormal_keeps_its_normals() {
    let scene =
        good("vertexnormal 0 0 0 0 0 1\nvertexnormal 1 0 0 0 1 0\nvertexnormal 0 1 0 1 0 0\ntrinormal 0 1 2");
    let t = scene.triangles[0];
    assert_eq!(scene.triangle_vertices(&t), [Vec3::ZERO, Vec3::X, Vec3::Y]);
    assert_eq!(scene.triangle_normals(&t), Some([Vec3::Z, Vec3::Y, Vec3::X]));
}

#[test]
fn suggestions_are_not_made_for_unrelated_words() {
    assert_eq!(bad("xyz"), "bad.test:3: xyz: unknown command");
    assert_eq!(bad("a"), "bad.test:3: a: unknown command");
}

#[test]
fn spheres_transforms_and_open_push_levels_are_held_to_the_memory_budget() {
    // Found by a hostile-input probe: 300,000 spheres (517 bytes each at the peak) were admitted
    // at 256 bytes a primitive, transforms were not counted, and 1,000,000 open pushTransform
    // lines took 187 MB under a budget of 20 MiB.
    let limits = Limits::for_memory(64 << 10);
    let first_error = |body: &str| match parse_str(&format!("{HEADER}{body}"), Path::new("bad.test"), &limits)
    {
        Err(SceneErrors::Parse(errors)) => errors[0].to_string(),
        other => panic!("{other:?}"),
    };
    assert_eq!(
        first_error(&"sphere 0 0 0 1\n".repeat(200)),
        "bad.test:105: sphere: 0 triangles, 103 spheres and 1 transform would take 64.4 KiB from the file to \
         the render (256, 640 and 384 bytes each, the first transform free); the memory budget is 64.0 KiB \
         (see --max-memory)"
    );
    assert_eq!(
        first_error(&"translate 1 0 0\nsphere 0 0 0 1\n".repeat(100)),
        "bad.test:132: sphere: 0 triangles, 65 spheres and 65 transforms would take 64.6 KiB from the file \
         to the render (256, 640 and 384 bytes each, the first transform free); the memory budget is 64.0 \
         KiB (see --max-memory)"
    );
    assert_eq!(
        first_error(&"pushTransform\n".repeat(300)),
        "bad.test:243: pushTransform: more than 240 levels of pushTransform open at once (272 bytes each: \
         63.8 KiB; the memory budget is 64.0 KiB, see --max-memory)"
    );
    // Within the budget: as many of each as it holds.
    let fits =
        format!("{HEADER}{}{}", "sphere 0 0 0 1\n".repeat(102), "pushTransform\npopTransform\n".repeat(500));
    assert!(parse_str(&fits, Path::new("good.test"), &limits).is_ok());
}
