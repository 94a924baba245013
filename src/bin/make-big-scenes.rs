//! Writes the big benchmark scenes of docs/performance.md into a scratch folder (they are data,
//! tens of MB each, and are never committed):
//!
//! - `copies-<mesh>.test`: rotated copies of a scanned mesh (as many as make about 10^6
//!   triangles, at most 16) as plain `vertex`/`tri` lines, the rotation baked into the
//!   coordinates (no transforms), 5 decimals, 1024×768;
//! - `models-<mesh>.test`: the same placements as `model` lines under transforms (the OBJ is
//!   loaded once, its triangles placed 16 times);
//! - `bumpy-1m.test`: the generated bumpy sphere of `rt bench --mesh` with 10^6 triangles, 1024×768.
//!
//! `cargo run --release --bin make-big-scenes -- MESH_DIR OUT_DIR` (MESH_DIR holds `*.obj`, e.g.
//! `../shared/meshes`).

use glam::{Mat4, Vec3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Most copies per scene, as a grid of 4 columns.
const MAX_COPIES: usize = 16;

/// Triangles a scene of copies aims at.
const TARGET_TRIANGLES: usize = 1_000_000;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(meshes), Some(out)) = (args.next(), args.next()) else {
        return Err("usage: make-big-scenes MESH_DIR OUT_DIR".into());
    };
    let (meshes, out) = (PathBuf::from(meshes), PathBuf::from(out));
    std::fs::create_dir_all(&out)?;
    // A 2×2 grey texture for the `model` scenes (the meshes may have no texture coordinates).
    std::fs::write(out.join("grey.ppm"), b"P3\n2 2\n255\n180 180 180 160 160 160 160 160 160 180 180 180\n")?;
    let mut objs: Vec<PathBuf> = std::fs::read_dir(&meshes)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    objs.sort();
    for obj in &objs {
        let stem = obj.file_stem().map_or("mesh".into(), |s| s.to_string_lossy().into_owned());
        let mesh = rt::model::Mesh::load(obj, usize::MAX)?;
        let placements = placements(&mesh);
        write(&out.join(format!("copies-{stem}.test")), &copies(&mesh, &placements))?;
        let local = out.join(format!("{stem}.obj"));
        std::fs::copy(obj, &local)?;
        write(&out.join(format!("models-{stem}.test")), &models(&mesh, &placements, &local))?;
    }
    let mut bumpy = rt::bench::generated_mesh(1_000_000);
    bumpy = bumpy.replacen("size 640 480", "size 1024 768", 1);
    write(&out.join("bumpy-1m.test"), &bumpy)?;
    Ok(())
}

fn write(path: &Path, text: &str) -> std::io::Result<()> {
    std::fs::write(path, text)?;
    println!("{}: {:.1} MB", path.display(), text.len() as f64 / 1e6);
    Ok(())
}

/// `world_from_object` of each copy: normalised to a unit box, turned about y by a different
/// angle (and tipped a little about x), placed on a grid of 4 columns in the z = 0 plane.
fn placements(mesh: &rt::model::Mesh) -> Vec<Mat4> {
    let copies = (TARGET_TRIANGLES as f64 / mesh.triangles.len() as f64).round().clamp(1.0, MAX_COPIES as f64)
        as usize;
    let rows = copies.div_ceil(4) as f32;
    let (lo, hi) = mesh.bounds();
    let size = (hi - lo).max_element().max(f32::MIN_POSITIVE);
    let centre = (lo + hi) * 0.5;
    let normalise = Mat4::from_scale(Vec3::splat(1.0 / size)) * Mat4::from_translation(-centre);
    (0..copies)
        .map(|k| {
            let (i, j) = ((k % 4) as f32, (k / 4) as f32);
            let turn = Mat4::from_rotation_y(k as f32 * 0.41) * Mat4::from_rotation_x(0.1 * (k % 3) as f32);
            Mat4::from_translation(Vec3::new((i - 1.5) * 1.1, (j - (rows - 1.0) * 0.5) * 1.1, 0.0))
                * turn
                * normalise
        })
        .collect()
}

/// Camera, light and material shared by both forms of a scene.
fn header(s: &mut String) {
    s.push_str("size 1024 768\ncamera 0 -1.2 5.2 0 0 0 0 1 0 45\n");
    s.push_str("point 3 3 6 1 1 1\ndirectional 0 -1 1 .3 .3 .3\n");
    s.push_str("ambient .1 .1 .1\ndiffuse .6 .55 .5\nspecular .2 .2 .2\nshininess 20\n");
}

fn copies(mesh: &rt::model::Mesh, placements: &[Mat4]) -> String {
    let mut s =
        String::with_capacity(placements.len() * (mesh.positions.len() * 40 + mesh.triangles.len() * 24));
    header(&mut s);
    let mut base = 0;
    for m in placements {
        for &p in &mesh.positions {
            let p = m.transform_point3(p);
            let _ = writeln!(s, "vertex {:.5} {:.5} {:.5}", p.x, p.y, p.z);
        }
        for t in &mesh.triangles {
            let _ =
                writeln!(s, "tri {} {} {}", base + t[0] as usize, base + t[1] as usize, base + t[2] as usize);
        }
        base += mesh.positions.len();
    }
    s
}

fn models(_mesh: &rt::model::Mesh, placements: &[Mat4], obj: &Path) -> String {
    let mut s = String::new();
    header(&mut s);
    let name = obj.file_name().map_or("mesh.obj".into(), |n| n.to_string_lossy().into_owned());
    for m in placements {
        // The matrix as translate, rotate and scale commands would need a decomposition; the
        // format has no `matrix` command, so write the three factors glam recovers.
        let (scale, rotation, translation) = m.to_scale_rotation_translation();
        let (axis, angle) = rotation.to_axis_angle();
        let _ = writeln!(s, "pushTransform");
        let _ = writeln!(s, "translate {} {} {}", translation.x, translation.y, translation.z);
        if angle != 0.0 {
            let _ = writeln!(s, "rotate {} {} {} {}", axis.x, axis.y, axis.z, angle.to_degrees());
        }
        let _ = writeln!(s, "scale {} {} {}", scale.x, scale.y, scale.z);
        let _ = writeln!(s, "model grey.ppm {name}");
        let _ = writeln!(s, "popTransform");
    }
    s
}
