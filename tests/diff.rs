//! `rt diff` as a gate in a script: exit status 0 within the limits, 1 past any of them, 2 for
//! usage and I/O errors; `--json` carries every measure and gate.

mod common;

use common::TempDir;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const RT: &str = env!("CARGO_BIN_EXE_rt");

fn rt(args: &[&str]) -> Output {
    Command::new(RT).args(args).stdin(Stdio::null()).output().expect("run rt")
}

/// A 10×10 grey image, and a copy with `n` pixels off by `by` in the red channel.
fn pair(dir: &TempDir, n: usize, by: u8) -> (String, String) {
    let a = vec![100u8; 300];
    let mut b = a.clone();
    for p in 0..n {
        b[p * 3] += by;
    }
    let (pa, pb) = (dir.arg("a.png"), dir.arg("b.png"));
    rt::image_io::write_rgb8(Path::new(&pa), 10, 10, &a).unwrap();
    rt::image_io::write_rgb8(Path::new(&pb), 10, 10, &b).unwrap();
    (pa, pb)
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn limits_decide_the_exit_status() {
    let dir = TempDir::new("limits");
    // 4 of 100 pixels off by 20 in one channel: RMSE sqrt(4·400/300) = 2.3094, 4% over 16.
    let (a, b) = pair(&dir, 4, 20);
    let run = |extra: &[&str]| {
        let mut args = vec!["diff", a.as_str(), b.as_str()];
        args.extend_from_slice(extra);
        rt(&args)
    };
    assert_eq!(run(&[]).status.code(), Some(0), "no limits: always 0");
    for (args, code) in [
        (&["--max-rmse", "2.4"][..], 0),
        (&["--max-rmse", "2.3"][..], 1),
        (&["--max-share-over", "16:4"][..], 0),
        (&["--max-share-over", "16:3.9"][..], 1),
        (&["--max-share-over", "20:0"][..], 0),
        (&["--max-share-over", "19:0"][..], 1),
        (&["--min-psnr", "40"][..], 0),
        (&["--min-psnr", "41"][..], 1),
        (&["--max-rmse", "9", "--max-share-over", "16:4", "--max-share-over", "0:3"][..], 1),
    ] {
        let o = run(args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(code), "{args:?}\n{out}{err}");
        if code == 1 {
            assert!(out.contains("FAIL"), "{out}");
            assert!(err.ends_with("of the diff's limits exceeded\n"), "{err}");
        } else {
            assert!(!out.contains("FAIL") && err.is_empty(), "{out}{err}");
        }
    }
    let (out, _) = text(&run(&["--max-rmse", "2.3"]));
    assert!(out.contains("FAIL        rmse <= 2.3 (measured 2.3094)"), "{out}");
}

#[test]
fn json_holds_the_measures_and_the_gates() {
    let dir = TempDir::new("json");
    let (a, b) = pair(&dir, 4, 20);
    let o = rt(&["diff", &a, &b, "--json", "--max-rmse", "1", "--max-share-over", "16:5"]);
    assert_eq!(o.status.code(), Some(1));
    let (out, _) = text(&o);
    assert_eq!(out.lines().count(), 1, "{out}");
    for field in [
        "\"width\":10,\"height\":10,\"rmse\":2.309",
        "\"max_diff\":20,",
        "\"threshold\":8,\"over_percent\":4,",
        "{\"gate\":\"max_rmse\",\"limit\":1,\"value\":2.309",
        "\"pass\":false}",
        "{\"gate\":\"max_share_over\",\"threshold\":16,\"limit\":5,\"value\":4,\"pass\":true}",
        "],\"pass\":false}",
    ] {
        assert!(out.contains(field), "`{field}` missing from {out}");
    }
    // Identical images: PSNR is infinite, written as null, and passes any minimum.
    let o = rt(&["diff", &a, &a, "--json", "--min-psnr", "100"]);
    assert_eq!(o.status.code(), Some(0));
    let (out, _) = text(&o);
    assert!(out.contains("\"psnr\":null") && out.ends_with("\"pass\":true}\n"), "{out}");
}

#[test]
fn usage_and_io_errors_exit_2() {
    let dir = TempDir::new("errors");
    let (a, b) = pair(&dir, 1, 1);
    let missing = dir.arg("missing.png");
    let small = dir.arg("small.png");
    rt::image_io::write_rgb8(Path::new(&small), 2, 2, &[0; 12]).unwrap();
    for args in [
        vec!["diff", &a, &missing],
        vec!["diff", &a, &small, "--max-rmse", "100"],
        vec!["diff", &a, &b, "--max-rmse", "-1"],
        vec!["diff", &a, &b, "--max-share-over", "16"],
        vec!["diff", &a, &b, "--max-share-over", "300:1"],
        vec!["diff", &a, &b, "--max-share-over", "16:101"],
        vec!["diff", &a, &b, "--min-psnr", "x"],
    ] {
        let o = rt(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o).1);
    }
    let (_, err) = text(&rt(&["diff", &a, &small]));
    assert_eq!(err, "rt: the images differ in size: 10x10 against 2x2\n");
}

/// Each image's size is checked against the memory budget from its header, before it is
/// decoded (found by a hostile-input probe: two 4000×4000 PNGs of 15 KB took 1.3 GB and 9 s,
/// and one of 16000² was killed after 20 s on its way to about 20 GB).
#[test]
fn images_are_held_to_the_memory_budget_before_decoding() {
    let dir = TempDir::new("budget");
    let a = dir.arg("big.png");
    rt::image_io::write_rgb8(Path::new(&a), 200, 200, &vec![7u8; 3 * 200 * 200]).unwrap();
    let o = rt(&["diff", "--max-memory", "1M", &a, &a]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(
        err,
        format!(
            "rt: image {a} is 200x200 pixels: comparing it would need 3.7 MiB (96 bytes a pixel); the memory \
             budget is 1.0 MiB (see --max-memory)\n"
        )
    );
    let o = rt(&["diff", "--max-memory", "4M", &a, &a]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    assert!(text(&o).0.contains("rmse        0.0000"), "{}", text(&o).0);
}
