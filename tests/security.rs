//! A scene cannot make rt write outside its folder, and reads only regular files, read-only,
//! resolved beside the scene file.

mod common;
use common::TempDir;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const RT: &str = env!("CARGO_BIN_EXE_rt");

fn rt(dir: &Path, args: &[&str]) -> Output {
    Command::new(RT).args(args).current_dir(dir).stdin(Stdio::null()).output().unwrap()
}

/// Runs rt, failing the test (instead of hanging) if it takes over 20 s.
fn rt_bounded(dir: &Path, args: &[&str]) -> Output {
    let mut child = Command::new(RT)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("rt {args:?} hangs");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const HEADER: &str = "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nsphere 0 0 0 1\n";

#[test]
fn absolute_output_is_refused_with_file_and_line() {
    let dir = TempDir::new("abs");
    let target = dir.path().join("elsewhere.png");
    dir.write("scenes/s.test", &format!("{HEADER}output {}\n", target.display()));
    let o = rt(dir.path(), &["scenes/s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("scenes/s.test:4: output: ") && e.contains("is an absolute path"), "{e}");
    assert!(e.contains("-o"), "the message says how to write elsewhere: {e}");
    assert!(!target.exists());
}

#[test]
fn output_climbing_out_with_dotdot_is_refused() {
    let dir = TempDir::new("dotdot");
    for name in ["../x.png", "a/../../x.png", "./../x.png", "..", "sub/.."] {
        dir.write("scenes/s.test", &format!("{HEADER}output {name}\n"));
        let o = rt(dir.path(), &["scenes/s.test"]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains("scenes/s.test:4: output: "), "{name}: {}", stderr(&o));
    }
    assert!(!dir.path().join("x.png").exists());
}

#[cfg(unix)]
#[test]
fn output_through_a_symbolic_link_out_of_the_folder_is_refused() {
    let dir = TempDir::new("symlink");
    let outside = TempDir::new("symlink-target");
    std::fs::create_dir_all(dir.path().join("scenes")).unwrap();
    std::os::unix::fs::symlink(outside.path(), dir.path().join("scenes/link")).unwrap();
    dir.write("scenes/s.test", &format!("{HEADER}output link/x.png\n"));
    let o = rt(dir.path(), &["scenes/s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("scenes/s.test:4: output: `link/x.png` leads out of the scene's folder"),
        "{}",
        stderr(&o)
    );
    assert!(!outside.path().join("x.png").exists());
    // A link that stays inside is fine.
    std::fs::create_dir_all(dir.path().join("scenes/real")).unwrap();
    std::os::unix::fs::symlink(dir.path().join("scenes/real"), dir.path().join("scenes/inner")).unwrap();
    dir.write("scenes/t.test", &format!("{HEADER}output inner/x.png\n"));
    let o = rt(dir.path(), &["-q", "scenes/t.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("scenes/real/x.png").exists());
}

#[test]
fn output_inside_the_folder_is_fine_even_through_dotdot() {
    let dir = TempDir::new("inside");
    std::fs::create_dir_all(dir.path().join("scenes/out")).unwrap();
    dir.write("scenes/s.test", &format!("{HEADER}output out/../out/x.png\n"));
    let o = rt(dir.path(), &["-q", "scenes/s.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("scenes/out/x.png").exists());
}

#[test]
fn dash_o_may_write_anywhere() {
    let dir = TempDir::new("dasho");
    dir.write("scenes/s.test", &format!("{HEADER}output /nonexistent/x.png\n"));
    let o = rt(dir.path(), &["-q", "-o", "../outside.png", "scenes/s.test"]);
    // `-o` is relative to the working folder, as command-line paths are.
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().parent().unwrap().join("outside.png").exists());
    let _ = std::fs::remove_file(dir.path().parent().unwrap().join("outside.png"));
}

const OBJ: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
                   f 1/1 2/2 3/3 4/4\n";

/// A 2×2 binary PPM.
fn ppm() -> Vec<u8> {
    let mut v = b"P6\n2 2\n255\n".to_vec();
    v.extend_from_slice(&[255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255]);
    v
}

#[test]
fn model_paths_resolve_beside_the_scene_not_the_working_folder() {
    let dir = TempDir::new("model");
    dir.write("scenes/assets/quad.obj", OBJ);
    std::fs::write(dir.path().join("scenes/assets/tex.ppm"), ppm()).unwrap();
    dir.write(
        "scenes/m.test",
        "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nambient 1 1 1\nmodel assets/tex.ppm assets/quad.obj\noutput m.png\n",
    );
    // Run from the parent and from an unrelated folder.
    let o = rt(dir.path(), &["-q", "scenes/m.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let elsewhere = TempDir::new("elsewhere");
    let scene = dir.path().join("scenes/m.test");
    let o = rt(elsewhere.path(), &["-q", scene.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("scenes/m.png").exists());
}

#[test]
fn a_directory_is_not_read_as_a_scene_mesh_or_texture() {
    let dir = TempDir::new("dirs");
    std::fs::create_dir_all(dir.path().join("scenes/adir.obj")).unwrap();
    std::fs::create_dir_all(dir.path().join("scenes/adir.ppm")).unwrap();
    dir.write("scenes/assets/quad.obj", OBJ);
    let o = rt(dir.path(), &["scenes"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("cannot read scene file scenes: is a directory, not a regular file"),
        "{}",
        stderr(&o)
    );
    dir.write("scenes/m.test", &format!("{HEADER}model adir.ppm adir.obj\n"));
    let o = rt(dir.path(), &["scenes/m.test"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("scenes/m.test:4: model: cannot read texture") && e.contains("is a directory"), "{e}");
    assert!(e.contains("scenes/m.test:4: model: cannot read model") && e.contains("is a directory"), "{e}");
}

#[cfg(unix)]
#[test]
fn fifos_and_devices_are_refused_without_blocking() {
    let dir = TempDir::new("fifo");
    let fifo = dir.path().join("pipe.obj");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    std::fs::write(dir.path().join("tex.ppm"), ppm()).unwrap();
    dir.write("m.test", &format!("{HEADER}model tex.ppm pipe.obj\n"));
    let o = rt_bounded(dir.path(), &["m.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a FIFO (named pipe), not a regular file"), "{}", stderr(&o));
    // The scene itself as a FIFO.
    let o = rt_bounded(dir.path(), &["pipe.obj"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a FIFO"), "{}", stderr(&o));
    // A device as mesh and as texture (an endless /dev/zero would never finish reading).
    dir.write("d.test", &format!("{HEADER}model /dev/zero /dev/zero\n"));
    let o = rt_bounded(dir.path(), &["d.test"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("cannot read texture /dev/zero: is a device, not a regular file"), "{e}");
    assert!(e.contains("cannot read model /dev/zero: is a device, not a regular file"), "{e}");
}

#[test]
fn files_a_scene_reads_are_opened_read_only() {
    // A read-only mesh and texture load (the files are opened for reading only) and are unchanged.
    let dir = TempDir::new("ro");
    let obj = dir.write("quad.obj", OBJ);
    std::fs::write(dir.path().join("tex.ppm"), ppm()).unwrap();
    for f in [&obj, &dir.path().join("tex.ppm")] {
        let mut p = std::fs::metadata(f).unwrap().permissions();
        p.set_readonly(true);
        std::fs::set_permissions(f, p).unwrap();
    }
    dir.write("m.test", "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nmodel tex.ppm quad.obj\noutput m.png\n");
    let before = std::fs::metadata(&obj).unwrap().modified().unwrap();
    let o = rt(dir.path(), &["-q", "m.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&obj).unwrap(), OBJ);
    assert_eq!(std::fs::metadata(&obj).unwrap().modified().unwrap(), before);
    let f = rt::util::fs::open_regular(&obj).unwrap();
    use std::io::Write;
    assert!((&f).write(b"x").is_err(), "open_regular gives a read-only handle");
}
