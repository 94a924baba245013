//! A scene cannot make rt write outside its folder, and reads only regular files, read-only,
//! resolved beside the scene file.

mod common;
use common::TempDir;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

mod limited;

/// Runs rt on (possibly hostile) input under the 2 GiB address-space limit and a time limit,
/// failing the test on a crash or a timeout (see `limited`).
fn rt(dir: &Path, args: &[&str]) -> Output {
    limited::rt_limited(dir, args, 120)
}

/// Runs rt, failing the test (instead of hanging) if it takes over 20 s.
fn rt_bounded(dir: &Path, args: &[&str]) -> Output {
    limited::rt_limited(dir, args, 20)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const HEADER: &str = "size 8 6\ncamera 0 0 5 0 0 0 0 1 0 45\nsphere 0 0 0 1\n";

#[test]
fn absolute_output_is_refused_with_file_and_line() {
    let dir = TempDir::new("abs");
    let target = dir.path().join("elsewhere.png");
    dir.write("scenes/s.test", format!("{HEADER}output {}\n", target.display()));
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
        dir.write("scenes/s.test", format!("{HEADER}output {name}\n"));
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
    dir.write("scenes/s.test", format!("{HEADER}output link/x.png\n"));
    let o = rt(dir.path(), &["scenes/s.test"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("scenes/s.test:4: output: `link/x.png` goes through the symbolic link `link`"),
        "{}",
        stderr(&o)
    );
    assert!(!outside.path().join("x.png").exists());
}

/// Round two: a symbolic link is refused at every component of a scene's `output`, even one that
/// stays inside (it could be swapped), and as the file itself; `-o` follows links as given.
#[test]
fn symbolic_links_are_refused_at_every_component_of_a_scene_output() {
    let dir = TempDir::new("links");
    std::fs::create_dir_all(dir.path().join("scenes/real/deep")).unwrap();
    std::os::unix::fs::symlink(dir.path().join("scenes/real"), dir.path().join("scenes/inner")).unwrap();
    std::os::unix::fs::symlink("deep", dir.path().join("scenes/real/hop")).unwrap();
    std::os::unix::fs::symlink("../elsewhere.png", dir.path().join("scenes/real/x.png")).unwrap();
    for (output, link) in [("inner/y.png", "inner"), ("real/hop/y.png", "real/hop")] {
        dir.write("scenes/t.test", format!("{HEADER}output {output}\n"));
        let o = limited::refused(dir.path(), &["scenes/t.test"], 20, "goes through the symbolic link");
        assert!(o.contains(&format!("`{output}` goes through the symbolic link `{link}`")), "{o}");
    }
    dir.write("scenes/t.test", format!("{HEADER}output real/x.png\n"));
    limited::refused(dir.path(), &["scenes/t.test"], 20, "`real/x.png` is the symbolic link `x.png`");
    assert!(!dir.path().join("scenes/elsewhere.png").exists());
    assert!(std::fs::symlink_metadata(dir.path().join("scenes/real/x.png")).unwrap().is_symlink());
    let o = limited::rt_limited(dir.path(), &["-q", "-o", "scenes/inner/z.png", "scenes/t.test"], 20);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("scenes/real/z.png").is_file());
}

/// Round two: the folder of a scene's output is opened once before the render, and the image is
/// created and renamed relative to that handle: a folder swapped for a symbolic link out of the
/// scene's folder during the render cannot lead the write outside (on the first round's code it
/// did: the path was checked at parse time and used again at write time).
#[test]
fn a_folder_swapped_for_a_link_during_the_render_cannot_lead_the_write_out() {
    let dir = TempDir::new("swap");
    let outside = TempDir::new("swap-outside");
    std::fs::create_dir_all(dir.path().join("sub")).unwrap();
    let scene = "size 240 240\ncamera 0 0 5 0 0 0 0 1 0 45\nareasamples 256\narea 2 2 4 1\narea -2 2 4 1\n\
                 diffuse 0.8 0.8 0.8\nsphere 0 0 0 1.5\noutput sub/out.png\n";
    dir.write("slow.test", scene);
    for wait in [300, 800, 2000] {
        let _ = std::fs::remove_file(dir.path().join("sub"));
        let _ = std::fs::rename(dir.path().join("sub.old"), dir.path().join("sub"));
        let mut child = Command::new(limited::RT)
            .args(["--threads", "2", "-q", "slow.test"])
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(wait));
        std::fs::rename(dir.path().join("sub"), dir.path().join("sub.old")).unwrap();
        std::os::unix::fs::symlink(outside.path(), dir.path().join("sub")).unwrap();
        let still_rendering = child.try_wait().unwrap().is_none();
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        assert!(!outside.path().join("out.png").exists(), "the image went through the swapped-in link");
        if still_rendering {
            assert!(dir.path().join("sub.old/out.png").is_file(), "the image is in the folder opened first");
            return;
        }
    }
    panic!("the render ended before the folder could be swapped");
}

/// Round two: no command writes over a file it reads: the scene (`rt scene.png` without an
/// `output` line; `--stats-json` naming the scene), the image of the same run (`-o x.png
/// --stats-json x.png`), a part of `rt merge`, an image of `rt diff`. Each is refused with status
/// 2 and the input is left as it was.
#[test]
fn no_command_writes_over_its_own_input() {
    let dir = TempDir::new("inputs");
    let text = HEADER.to_string();
    dir.write("scene.png", &text);
    limited::refused(dir.path(), &["scene.png"], 20, "scene.png: would overwrite the scene file");
    assert_eq!(std::fs::read_to_string(dir.path().join("scene.png")).unwrap(), text);
    dir.write("s.test", format!("{HEADER}output s.png\n"));
    limited::refused(
        dir.path(),
        &["--stats-json", "s.test", "s.test"],
        20,
        "s.test: would overwrite a scene file",
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("s.test")).unwrap(),
        format!("{HEADER}output s.png\n")
    );
    // An image named as the run's --stats-json file, by -o or by the scene's `output`, and a
    // --stats-json file in a missing folder: refused before the render, so an older image of
    // that name is kept.
    let names_both = "names both an image of this run and its --stats-json file";
    for (args, image) in [
        (&["-o", "x.png", "--stats-json", "x.png", "s.test"][..], "x.png"),
        (&["--stats-json", "./s.png", "s.test"][..], "s.png"),
    ] {
        dir.write(image, "an older image");
        limited::refused(dir.path(), args, 20, &format!("{image}: {names_both}"));
        assert_eq!(std::fs::read_to_string(dir.path().join(image)).unwrap(), "an older image");
    }
    limited::refused(
        dir.path(),
        &["-o", "x.png", "--stats-json", "missing/s.json", "s.test"],
        20,
        "missing/s.json: cannot write into folder missing",
    );
    assert_eq!(std::fs::read_to_string(dir.path().join("x.png")).unwrap(), "an older image");
    std::fs::remove_file(dir.path().join("s.png")).unwrap();
    // Parts for merge.
    for k in ["1", "2"] {
        let o = limited::rt_limited(dir.path(), &["-q", "--tile", &format!("{k}/2"), "s.test"], 20);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let part = "s.part-1-of-2.png";
    let before = std::fs::read(dir.path().join(part)).unwrap();
    limited::refused(
        dir.path(),
        &["merge", "-o", part, part, "s.part-2-of-2.png"],
        20,
        "s.part-1-of-2.png: would overwrite one of the parts",
    );
    assert_eq!(std::fs::read(dir.path().join(part)).unwrap(), before);
    let o = limited::rt_limited(dir.path(), &["-q", "s.test"], 20);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    limited::refused(
        dir.path(),
        &["diff", "--heatmap", "x.png", "x.png", "s.png"],
        20,
        "would overwrite the image compared",
    );
    limited::refused(
        dir.path(),
        &["diff", "--heatmap", "s.png", "x.png", "s.png"],
        20,
        "would overwrite the reference",
    );
}

/// Round two: the heatmap of `rt diff` goes through a temporary renamed into place, with every
/// error checked: a failed write is an error (status 2, as `rt diff` reports I/O errors), leaves
/// what was there and no temporary.
#[test]
fn the_heatmap_is_written_through_a_temporary() {
    let dir = TempDir::new("heatmap");
    dir.write("s.test", format!("{HEADER}output s.png\n"));
    let o = limited::rt_limited(dir.path(), &["-q", "s.test"], 20);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = limited::rt_limited(dir.path(), &["diff", "--heatmap", "map.png", "s.png", "s.png"], 20);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(&std::fs::read(dir.path().join("map.png")).unwrap()[1..4], b"PNG");
    std::fs::create_dir(dir.path().join("taken.png")).unwrap();
    let o = limited::rt_limited(dir.path(), &["diff", "--heatmap", "taken.png", "s.png", "s.png"], 20);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("heatmap: cannot write image taken.png"), "{}", stderr(&o));
    assert!(dir.path().join("taken.png").is_dir());
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["map.png", "s.png", "s.test", "taken.png"], "no temporary left");
}

/// Round two: temporaries of processes that no longer run are removed by the next write of the
/// same file; one of a live process (this test's) is left alone.
#[test]
fn stale_temporaries_of_dead_processes_are_removed() {
    let dir = TempDir::new("stale");
    dir.write("s.test", format!("{HEADER}output s.png\n"));
    // Above any pid the kernel hands out (pid_max is at most 2^22).
    let dead = ".s.png.rt-9999999.tmp";
    let live = format!(".s.png.rt-{}.tmp", std::process::id());
    dir.write(dead, "half an image");
    dir.write(&live, "another run's image");
    let o = limited::rt_limited(dir.path(), &["-q", "s.test"], 20);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!dir.path().join(dead).exists(), "a dead process's temporary is removed");
    assert!(dir.path().join(&live).exists(), "a live process's temporary is kept");
    assert!(dir.path().join("s.png").is_file());
}

/// Round two: `rt diff` and `rt merge` read only regular files, from the handle they checked: a
/// FIFO is refused at once instead of blocking forever; and a texture is decoded from the handle
/// that was checked (`Texture::load` opens it itself, so nothing can be swapped in between).
#[cfg(unix)]
#[test]
fn diff_merge_and_textures_refuse_fifos_without_blocking() {
    let dir = TempDir::new("fifo2");
    let made = Command::new("mkfifo").arg(dir.path().join("fifo.png")).status().expect("mkfifo");
    assert!(made.success());
    std::fs::write(dir.path().join("a.ppm"), ppm()).unwrap();
    limited::refused(
        dir.path(),
        &["diff", "a.ppm", "fifo.png"],
        20,
        "fifo.png: is a FIFO (named pipe), not a regular file",
    );
    limited::refused(
        dir.path(),
        &["merge", "-o", "m.png", "fifo.png"],
        20,
        "is a FIFO (named pipe), not a regular file",
    );
    let fifo = dir.path().join("fifo.png");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(rt::texture::Texture::load(&fifo, 1 << 30).map(|_| ()));
    });
    let result = rx.recv_timeout(Duration::from_secs(10)).expect("Texture::load blocks on a FIFO");
    assert!(result.unwrap_err().to_string().contains("is a FIFO"));
}

#[test]
fn output_inside_the_folder_is_fine_even_through_dotdot() {
    let dir = TempDir::new("inside");
    std::fs::create_dir_all(dir.path().join("scenes/out")).unwrap();
    dir.write("scenes/s.test", format!("{HEADER}output out/../out/x.png\n"));
    let o = rt(dir.path(), &["-q", "scenes/s.test"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(dir.path().join("scenes/out/x.png").exists());
}

#[test]
fn dash_o_may_write_anywhere() {
    let dir = TempDir::new("dasho");
    dir.write("scenes/s.test", format!("{HEADER}output /nonexistent/x.png\n"));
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
    dir.write("scenes/m.test", format!("{HEADER}model adir.ppm adir.obj\n"));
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
    dir.write("m.test", format!("{HEADER}model tex.ppm pipe.obj\n"));
    let o = rt_bounded(dir.path(), &["m.test"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a FIFO (named pipe), not a regular file"), "{}", stderr(&o));
    // The scene itself as a FIFO.
    let o = rt_bounded(dir.path(), &["pipe.obj"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a FIFO"), "{}", stderr(&o));
    // A device as mesh and as texture (an endless /dev/zero would never finish reading).
    dir.write("d.test", format!("{HEADER}model /dev/zero /dev/zero\n"));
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
